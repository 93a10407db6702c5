"""Station latency and CPU at 30 fps, 720p: capture -> /ws/track message, and serve's CPU.

    .venv/bin/python bench/bench_station_latency.py [--seconds 30] [--frames 300]
    .venv/bin/python bench/bench_station_latency.py --uplink [--live-source] [--dump FILE]

Renders a 720p approach with the simulator (`runway-tracker simulate approach`), serves it as a
live 30 fps camera (`runway-tracker serve --source video.mp4 ...`: the file played in real time,
looping), connects a websocket client to /ws/track and prints:
- latency from the frame's capture stamp to the websocket message arriving in this process
  (both on CLOCK_MONOTONIC, the same clock across processes on Linux): p50 / p99 / max;
- frames processed per second by the station (from /api/health) vs the 30 fps offered;
- CPU used by the serve process (utime + stime from /proc/PID/stat) in % of one core;
- the station's own per-frame timings (lag, step, total) from /api/health.

--uplink: instead, the MAVLink figures of issue 7 in real time. The station of
tests/integration/test_mavlink_station.py (the live simulated camera, approach seed 1,
600 -> 150 m at 30 fps, on the monotonic clock: frames the worker is late for are dropped)
runs the Runtime worker with all five uplink profiles at 10 Hz to a fake vehicle on a real
UDP socket, and prints: capture -> send latency p50 / p99 / max over the guidance sends (the
uplink's own measurement, clock read just before sendto), the worker's timings, the rate of
every message type at the vehicle (per run of guidance), the gate's rejections, the share of
GPS_INPUT within 2 sigma of truth, and the mid-run message of each type with its fields
(--dump FILE writes them as JSON).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np
import websockets

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from service.guidance.settings import PROFILES
from tests.e2e.station_server import free_port, wait_until
from tests.integration.test_mavlink_station import (
    dump_messages,
    run_station,
    summary,
    type_rates_hz,
)

CLK_TCK = os.sysconf("SC_CLK_TCK")


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


async def collect(url: str, seconds: float) -> list[float]:
    lat: list[float] = []
    async with websockets.connect(url, max_size=None) as ws:
        end = time.monotonic() + seconds
        last_seq = -1
        while time.monotonic() < end:
            msg = json.loads(await asyncio.wait_for(ws.recv(), 10))
            now = time.monotonic()
            if msg["seq"] is not None and msg["seq"] != last_seq and not msg["camera_stalled"]:
                last_seq = msg["seq"]
                lat.append(1e3 * (now - msg["t_capture_s"]))
    return lat


def uplink_figures(dump: Path | None, live_source: bool) -> int:
    run = run_station(realtime=True, profiles=PROFILES, live_source=live_source)
    s = summary(run)
    print(f"machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}")
    print(
        f"frames processed {s['frames']} of {s['frames'] + s['dropped_frames']} "
        f"(dropped {s['dropped_frames']}); chain-valid {s['chain_valid_frames']}, "
        f"runtime-valid {s['runtime_valid_frames']}"
    )
    lat = s["latency_ms"]
    if lat["n"]:
        print(
            f"capture -> send latency over {lat['n']} sends: p50 {lat['p50']:.1f} ms, "
            f"p99 {lat['p99']:.1f} ms, max {lat['max']:.1f} ms"
        )
    for k in ("lag_ms", "step_ms", "uplink_ms", "total_ms"):
        t = run.timing[k]
        if t["p50"] is not None:
            print(f"  worker {k:9s} p50 {t['p50']:.1f}  p99 {t['p99']:.1f}  max {t['max']:.1f}")
    for name, (n, rates) in sorted(type_rates_hz(run).items()):
        print(f"  {name:24s} {n:4d} received, rate per run {rates} Hz")
    print(f"all signed: {s['all_signed']}; gate rejections: {s['gate_rejected']}")
    if s["share_within_2sigma"] is not None:
        print(f"GPS_INPUT within 2 sigma of truth: {s['within_2sigma']} / {s['truth_compared']}")
    msgs = dump_messages(run)
    text = json.dumps(msgs, indent=2, default=str)
    if dump is not None:
        dump.write_text(text + "\n", encoding="utf-8")
        print(f"mid-run message of each type written to {dump}")
    else:
        print(text)
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--keep", type=Path, help="reuse/keep the rendered clip in this folder")
    ap.add_argument("--uplink", action="store_true", help="MAVLink uplink figures instead")
    ap.add_argument("--dump", type=Path, help="with --uplink: write the messages here (JSON)")
    ap.add_argument(
        "--live-source",
        action="store_true",
        help="with --uplink: the camera behind serve's LiveSource capture thread (stamps at "
        "arrival, after rendering: no truth comparison)",
    )
    args = ap.parse_args()
    if args.uplink:
        return uplink_figures(args.dump, args.live_source)
    tmp = Path(tempfile.mkdtemp(prefix="bench_station_"))
    clip_dir = args.keep or tmp / "clip"
    if not (clip_dir / "video.mp4").is_file():
        print(f"rendering {args.frames} frames of 'approach' (720p) into {clip_dir} ...")
        subprocess.run(
            [
                sys.executable,
                "-m",
                "service",
                "simulate",
                "approach",
                "--out",
                str(clip_dir),
                "--frames",
                str(args.frames),
                "--start-range-m",
                "1500",
            ],
            check=True,
        )
    port = free_port()
    cmd = [
        sys.executable,
        "-m",
        "service",
        "serve",
        "--port",
        str(port),
        "--source",
        str(clip_dir / "video.mp4"),
        "--camera",
        str(clip_dir / "camera.yaml"),
        "--station",
        str(clip_dir / "station.yaml"),
        "--recordings",
        str(tmp / "rec.sqlite"),
    ]
    print("$", " ".join(cmd))
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    base = f"http://127.0.0.1:{port}"
    try:

        def health() -> dict[str, Any]:
            with urllib.request.urlopen(base + "/api/health", timeout=5) as r:
                return dict(json.loads(r.read()))

        wait_until(lambda: health()["pipeline"]["frames"] > 30, 120, "serve to run")
        f0, c0, t0 = health()["pipeline"]["frames"], cpu_s(proc.pid), time.monotonic()
        lat = asyncio.run(collect(base.replace("http", "ws") + "/ws/track", args.seconds))
        h = health()
        f1, c1, t1 = h["pipeline"]["frames"], cpu_s(proc.pid), time.monotonic()
    finally:
        proc.terminate()
        proc.wait(20)
    a = np.array(lat)
    p = h["pipeline"]
    print(f"machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}")
    print(
        f"offered 30.0 fps 1280x720; processed {(f1 - f0) / (t1 - t0):.1f} fps; "
        f"camera fps {h['camera']['fps']:.1f}, dropped {h['camera']['dropped_frames']}"
    )
    print(
        f"capture -> /ws/track latency over {a.size} messages: p50 {np.percentile(a, 50):.1f} ms, "
        f"p99 {np.percentile(a, 99):.1f} ms, max {a.max():.1f} ms"
    )
    print(f"serve CPU: {100 * (c1 - c0) / (t1 - t0):.0f} % of one core")
    for k in ("lag_ms", "step_ms", "total_ms"):
        print(f"  {k:9s} p50 {p[k]['p50']:.1f}  p99 {p[k]['p99']:.1f}  max {p[k]['max']:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
