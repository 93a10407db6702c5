"""Per-frame cost of the core chain excluding decode, at 720p and 1080p, tracking vs searching.

    .venv/bin/python bench/bench_core.py [--frames N]

Renders the simulator's `approach` (1280x720) and `fhd-approach` (1920x1080) scenarios for N
frames (default 240), decodes every frame into memory first, then times `step` alone:

- tracking: the chain as it runs (frames whose output used a gated window);
- searching: the same frames with the track dropped before each step (whole-frame search).

Prints median and p99 in milliseconds. Figures only; no assertion.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from calibration.camera_file import load_camera
from service.adapters.sources import VideoFileSource
from service.frame import Frame
from service.pipeline import ChainConfig, initial_state, step


def _frames(video: Path) -> list[Frame]:
    out = []
    with VideoFileSource(video) as src:
        while (f := src.read()) is not None:
            out.append(f)
    return out


def _bench(video: Path, camera: Path) -> dict[str, list[float]]:
    cam = load_camera(camera)
    frames = _frames(video)
    times: dict[str, list[float]] = {"tracking": [], "searching": [], "acquiring": []}
    state = initial_state(cam, ChainConfig(wingspan_m=8.5))
    for f in frames:
        t0 = time.perf_counter()
        state, out = step(state, f)
        dt = time.perf_counter() - t0
        times["tracking" if out.gate_xyxy is not None else "acquiring"].append(dt)
    state = initial_state(cam, ChainConfig(wingspan_m=8.5))
    for f in frames:
        state = replace(state, track=None)
        t0 = time.perf_counter()
        state, _ = step(state, f)
        times["searching"].append(time.perf_counter() - t0)
    return times


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=240)
    args = ap.parse_args()
    print(f"{'video':>10} {'mode':>10} {'frames':>7} {'median ms':>10} {'p99 ms':>8}")
    with tempfile.TemporaryDirectory() as tmp:
        for scenario, label in (("approach", "720p"), ("fhd-approach", "1080p")):
            d = Path(tmp) / scenario
            subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "service",
                    "simulate",
                    scenario,
                    "--out",
                    str(d),
                    "--frames",
                    str(args.frames),
                    "--seed",
                    "1",
                ],
                check=True,
                capture_output=True,
            )
            times = _bench(d / "video.mp4", d / "camera.yaml")
            for mode in ("tracking", "searching", "acquiring"):
                t = np.array(times[mode]) * 1e3
                if len(t) == 0:
                    print(f"{label:>10} {mode:>10} {0:>7}")
                    continue
                print(
                    f"{label:>10} {mode:>10} {len(t):>7} {np.median(t):>10.2f} "
                    f"{np.percentile(t, 99):>8.2f}"
                )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
