"""Camera robustness on a real network stream served by ffmpeg, killed and restored 20 times.

The camera is `ffmpeg -re -stream_loop -1 -i clip.mp4 ... -listen 1 http://127.0.0.1:PORT/cam`
(an MJPEG-over-HTTP IP camera). The issue asked for `-f rtsp -rtsp_flags listen`, but the RTSP
*muxer* of Debian's ffmpeg (5.1) has no listen mode (`ffmpeg -h muxer=rtsp`: it only connects
to a server), so ffmpeg alone cannot be an RTSP server; the HTTP listener exercises the same
client path (OpenCV's FFmpeg network input through the core's LiveCaptureSource).

Each cycle: SIGKILL the camera, leave it dead for a random 0.35-0.7 s (longer than
stale_after_s), restart it, and measure from the moment it listens again until LiveSource
delivers a frame. Every read is timed.
The 100-cycle version is bench/bench_station_camera.py.
"""

from __future__ import annotations

from pathlib import Path

from tests.e2e.camera_server import kill_restore_cycles, make_clip

CYCLES = 20
RECOVERY_LIMIT_S = 2.0
READ_LIMIT_S = 0.5


def test_station_recovers_from_camera_kills(tmp_path: Path) -> None:
    stats = kill_restore_cycles(make_clip(tmp_path / "clip.mp4"), CYCLES)
    print(stats.summary())
    assert len(stats.recoveries_s) == CYCLES
    assert max(stats.recoveries_s) < RECOVERY_LIMIT_S
    assert stats.longest_read_s < READ_LIMIT_S
    assert stats.rss_kib[-1] - stats.rss_kib[0] < 40 * 1024, "memory grows with reconnects"
    assert stats.opens >= CYCLES + 1
