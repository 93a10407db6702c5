"""Render speed of the simulator: CPU milliseconds per frame on one core (prints figures).

Run: .venv/bin/python bench/bench_render.py [--frames N] [--scenario NAME]
CPU time (time.process_time) is reported beside wall time because the machine may be shared;
OpenCV is limited to one thread so the figure is a one-core figure.
"""

from __future__ import annotations

import argparse
import statistics
import time

import cv2

from service.sim.render import Renderer
from service.sim.scenario import make_scenario


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--frames", type=int, default=60, help="frames spread over the scenario")
    ap.add_argument("--scenario", default="approach")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    for name in (
        (args.scenario, "fhd-approach") if args.scenario == "approach" else (args.scenario,)
    ):
        sc = make_scenario(name, seed=1)
        t0 = time.perf_counter()
        r = Renderer(sc)
        setup_s = time.perf_counter() - t0
        n = r.n_frames
        idx = [round(i * (n - 1) / max(1, args.frames - 1)) for i in range(args.frames)]
        cpu_ms, wall_ms, by_range = [], [], []
        for i in idx:
            c0, w0 = time.process_time(), time.perf_counter()
            _, tr = r.render(i)
            cpu_ms.append(1000 * (time.process_time() - c0))
            wall_ms.append(1000 * (time.perf_counter() - w0))
            by_range.append((tr.range_m, cpu_ms[-1]))
        w, h = r.cam.image_size_wh
        print(f"{name} {w}x{h}: set-up {setup_s:.2f} s; {len(idx)} frames")
        print(f"  cpu ms/frame: mean {statistics.mean(cpu_ms):.1f}  median "
              f"{statistics.median(cpu_ms):.1f}  max {max(cpu_ms):.1f}")  # fmt: skip
        print(f"  wall ms/frame: mean {statistics.mean(wall_ms):.1f}  max {max(wall_ms):.1f}")
        for lo, hi in ((0, 300), (300, 1000), (1000, 2000), (2000, 1e9)):
            sel = [c for rg, c in by_range if lo <= rg < hi]
            if sel:
                print(f"  range {lo:>4}-{hi if hi < 1e9 else 'inf'} m: "
                      f"cpu mean {statistics.mean(sel):.1f} ms ({len(sel)} frames)")  # fmt: skip


if __name__ == "__main__":
    main()
