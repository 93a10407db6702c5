"""Camera robustness on a real RTSP stream, killed and restored 20 times.

- RTSP: ffmpeg encodes a looping clip (`-re -stream_loop -1 -i clip.mp4`) to RTP and a small
  RTSP server relays it over TCP (tests/e2e/rtsp_camera.py). The issue's
  `ffmpeg ... -f rtsp -rtsp_flags listen rtsp://...` cannot run with Debian's ffmpeg 5.1: its
  RTSP muxer has no listen mode (`ffmpeg -h muxer=rtsp`), so the server role is played here.
- (bench only, `--camera http`) ffmpeg's own HTTP listener, `-f mpjpeg -listen 1 http://...`.

It goes through the core's LiveCaptureSource (OpenCV's FFmpeg network input) inside
LiveSource. Each cycle: SIGKILL the camera, leave it dead for a random 0.35-0.7 s (longer than
stale_after_s), restart it, and measure from the moment it listens again until LiveSource
delivers a frame. Every read is timed. The 100-cycle version is bench/bench_station_camera.py.
"""

from __future__ import annotations

from pathlib import Path

from tests.e2e.camera_server import kill_restore_cycles, make_clip
from tests.e2e.rtsp_camera import RtspCamera

CYCLES = 20
RECOVERY_LIMIT_S = 2.0
READ_LIMIT_S = 0.5


def test_station_recovers_from_rtsp_camera_kills(tmp_path: Path) -> None:
    stats = kill_restore_cycles(RtspCamera(make_clip(tmp_path / "clip.mp4"), tmp_path), CYCLES)
    print(f"rtsp: {stats.summary()}")
    assert len(stats.recoveries_s) == CYCLES
    assert max(stats.recoveries_s) < RECOVERY_LIMIT_S
    assert stats.longest_read_s < READ_LIMIT_S
    assert stats.rss_kib[-1] - stats.rss_kib[0] < 40 * 1024, "memory grows with reconnects"
    assert stats.opens >= CYCLES + 1
