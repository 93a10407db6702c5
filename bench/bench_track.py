"""`track` time vs pure decode time on a 720p mp4v video (issue 2: ratio <= 1.5).

    .venv/bin/python bench/bench_track.py [--video FILE --camera FILE] [--frames N] [--repeat K]
                                          [--start-range-m M] [--search-every N]

Without --video, renders the simulator's approach (`runway-tracker simulate approach
--frames N`, 1280x720 mp4v; --start-range-m starts it nearer: the default 3 km is all
whole-frame search, a start at 800 m is tracked from the first second) into a temporary
folder first. Prints the decode-only time
(OpenCV read loop through service.adapters.sources.VideoFileSource), the `track` time (the
same decode + the core chain + the CSV, as the CLI runs it) and their ratio, in wall time
and in CPU time (all threads; less sensitive to other jobs on a shared machine). With
--repeat K, both are run K times in turn and the fastest of each is printed (other jobs on a
shared machine only ever add time). The 1-minute load average is printed before and after
(other jobs on a shared machine). --search-every N runs `track --search-every N` (the
whole-frame search only every N-th frame while there is no track; a behaviour change, off
by default). Figures only.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from service.adapters.sources import VideoFileSource


def decode_only(video: Path) -> tuple[int, float, float]:
    """(frames, wall s, CPU s of this process, all its threads)."""
    t0, c0 = time.perf_counter(), time.process_time()
    n = 0
    with VideoFileSource(video) as src:
        while src.read() is not None:
            n += 1
    return n, time.perf_counter() - t0, time.process_time() - c0


def _children_cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def track(video: Path, camera: Path, out: Path, search_every: int = 1) -> tuple[float, float]:
    """(wall s, CPU s) of one `track` run in a child process."""
    t0, c0 = time.perf_counter(), _children_cpu_s()
    subprocess.run(
        [
            sys.executable,
            "-m",
            "service",
            "track",
            str(video),
            "--camera",
            str(camera),
            "--wingspan",
            "8.5",
            "--out",
            str(out),
            "--no-progress",
            "--search-every",
            str(search_every),
        ],
        check=True,
        capture_output=True,
    )
    return time.perf_counter() - t0, _children_cpu_s() - c0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--video", type=Path)
    ap.add_argument("--camera", type=Path)
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--repeat", type=int, default=1, help="runs of each; the fastest is shown")
    ap.add_argument("--start-range-m", type=float, help="range at the start of the rendered clip")
    ap.add_argument(
        "--search-every",
        type=int,
        default=1,
        help="track --search-every N (1: the default)",
    )
    args = ap.parse_args()
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        video, camera = args.video, args.camera
        if video is None:
            d = Path(tmp) / "approach"
            subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "service",
                    "simulate",
                    "approach",
                    "--out",
                    str(d),
                    "--frames",
                    str(args.frames),
                    "--seed",
                    "1",
                    *(
                        ()
                        if args.start_range_m is None
                        else ("--start-range-m", str(args.start_range_m))
                    ),
                ],
                check=True,
                capture_output=True,
            )
            video, camera = d / "video.mp4", d / "camera.yaml"
        if camera is None:
            ap.error("--camera is required with --video")
        t_dec = t_import = t_trk = c_dec = c_trk = float("inf")
        n = 0
        for _ in range(max(1, args.repeat)):
            n, dt, dc = decode_only(video)
            t_dec, c_dec = min(t_dec, dt), min(c_dec, dc)
            # Process start-up (imports) is part of what a user waits for; time it separately.
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-c", "import service.commands.track"], check=True)
            t_import = min(t_import, time.perf_counter() - t0)
            wall, cpu = track(video, camera, Path(tmp) / "track.csv", args.search_every)
            t_trk, c_trk = min(t_trk, wall), min(c_trk, cpu)
    print(f"video            {video.name}: {n} frames")
    print(f"decode only      {t_dec:7.2f} s  ({1e3 * t_dec / n:6.2f} ms/frame)")
    label = "track (CLI)" if args.search_every == 1 else f"track -s {args.search_every}"
    print(f"{label:16} {t_trk:7.2f} s  ({1e3 * t_trk / n:6.2f} ms/frame)")
    print(f"  of which start-up (python + imports) {t_import:.2f} s")
    print(f"ratio track / decode            {t_trk / t_dec:5.2f}")
    print(f"ratio without start-up          {(t_trk - t_import) / t_dec:5.2f}")
    # CPU time is less sensitive to other jobs than wall time (it counts OpenCV's threads).
    print(f"CPU: decode {c_dec:.2f} s, track {c_trk:.2f} s, ratio {c_trk / c_dec:5.2f}")
    print(f"load average (1 min)            {load0:.2f} before, {os.getloadavg()[0]:.2f} after")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
