"""Camera robustness, 100 cycles: a network camera (RTSP by default) killed and restored.

    .venv/bin/python bench/bench_station_camera.py [--cycles 100] [--camera rtsp|http]

Prints recovery time after each restore (p50/p99/max), the longest LiveSource.read() call,
and the RSS of this process after the first and the last cycle (memory must not grow).
The 20-cycle version is tests/integration/test_live_source_network.py.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.e2e.camera_server import CameraServer, kill_restore_cycles, make_clip
from tests.e2e.rtsp_camera import RtspCamera


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=100)
    ap.add_argument("--camera", choices=["rtsp", "http"], default="rtsp")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="bench_camera_"))
    clip = make_clip(work / "clip.mp4")
    cam = RtspCamera(clip, work) if args.camera == "rtsp" else CameraServer(clip)
    stats = kill_restore_cycles(cam, args.cycles)
    print(f"{args.camera}: {stats.summary()}")
    rss = stats.rss_kib
    print("RSS by cycle (KiB):", " ".join(str(v) for v in rss[:: max(1, len(rss) // 10)]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
