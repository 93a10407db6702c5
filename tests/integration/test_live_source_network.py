"""Camera robustness on a real network stream served by ffmpeg, killed and restored 20 times.

The camera is `ffmpeg -re -stream_loop -1 -i clip.mp4 ... -listen 1 http://127.0.0.1:PORT/cam`
(an MJPEG-over-HTTP IP camera). The issue asked for `-f rtsp -rtsp_flags listen`, but the RTSP
*muxer* of Debian's ffmpeg (5.1) has no listen mode (`ffmpeg -h muxer=rtsp`: it only connects
to a server), so ffmpeg alone cannot be an RTSP server; the HTTP listener exercises the same
client path (OpenCV's FFmpeg network input through the core's LiveCaptureSource).

Each cycle: SIGKILL the camera, leave it dead for a random 0.35-0.7 s (longer than stale_after_s), restart it, and measure
from the moment it listens again until LiveSource delivers a frame. Every read is timed.
The 100-cycle version is bench/bench_station_camera.py.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from service.adapters.live import LiveSource
from service.adapters.sources import open_source
from tests.e2e.camera_server import CameraServer, make_clip, rss_kib

CYCLES = 20
RECOVERY_LIMIT_S = 2.0
READ_LIMIT_S = 0.5


def test_station_recovers_from_camera_kills(tmp_path: Path) -> None:
    clip = make_clip(tmp_path / "clip.mp4")
    cam = CameraServer(clip)
    rng = np.random.default_rng(11)
    recoveries: list[float] = []
    longest_read = 0.0
    rss: list[int] = []
    src = LiveSource(
        lambda: open_source(cam.url),
        name="ipcam",
        read_deadline_s=0.25,
        retry_initial_s=0.05,
        retry_max_s=0.4,
        hang_s=1.0,
        stale_after_s=0.3,
    )
    cam.start()
    try:
        with src:

            def timed_read() -> bool:
                nonlocal longest_read
                t0 = time.monotonic()
                try:
                    ok = src.read() is not None
                except Exception:
                    ok = False
                longest_read = max(longest_read, time.monotonic() - t0)
                return ok

            end = time.monotonic() + 20
            while not timed_read():
                assert time.monotonic() < end, "no first frame from the camera"
            for cycle in range(CYCLES):
                for _ in range(5):
                    timed_read()
                cam.kill()
                dead_until = time.monotonic() + float(rng.uniform(0.35, 0.7))
                while time.monotonic() < dead_until:
                    timed_read()
                assert not src.health().healthy
                t_listen = cam.start()
                while not timed_read():
                    assert time.monotonic() - t_listen < 10, f"cycle {cycle}: no recovery"
                recoveries.append(time.monotonic() - t_listen)
                rss.append(rss_kib())
            h = src.health()
    finally:
        cam.kill()
    r = np.array(recoveries)
    print(
        f"{CYCLES} kills: recovery after restart p50 {np.median(r):.2f} s, max {r.max():.2f} s; "
        f"longest read {longest_read * 1e3:.0f} ms; RSS after cycle 1 {rss[0]} KiB, "
        f"after cycle {CYCLES} {rss[-1]} KiB; opens {h.opens}, open failures "
        f"{h.open_failures}, abandoned reads {h.abandoned_reads}"
    )
    assert r.max() < RECOVERY_LIMIT_S
    assert longest_read < READ_LIMIT_S
    assert rss[-1] - rss[0] < 40 * 1024, "memory grows with each reconnect"
    assert h.opens >= CYCLES + 1
