"""A network camera for tests and benchmarks: ffmpeg serving a looping clip over HTTP.

`CameraServer(clip).start()` runs
`ffmpeg -re -stream_loop -1 -i clip.mp4 -c:v mjpeg -f mpjpeg -listen 1 http://127.0.0.1:PORT/cam`
and returns once the port is listening (seen in /proc/net/tcp, without connecting: the ffmpeg
listener accepts a single client); `kill()` SIGKILLs it, as a camera losing power.
"""

from __future__ import annotations

import os
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np

from service.adapters.live import LiveSource
from service.adapters.sources import open_source
from service.errors import SourceError
from tests.e2e.station_server import free_port

LISTEN_STATE = "0A"


def make_clip(path: Path, frames: int = 60, size_wh: tuple[int, int] = (320, 240)) -> Path:
    """A short mp4v clip with a frame counter drawn on a seeded noise background."""
    w, h = size_wh
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"mp4v"), 30.0, (w, h))
    rng = np.random.default_rng(0)
    base = rng.integers(60, 200, (h, w, 3), dtype=np.uint8)
    for i in range(frames):
        img = base.copy()
        cv2.putText(img, f"{i:03d}", (w // 4, h // 2), cv2.FONT_HERSHEY_SIMPLEX, 2, (255,) * 3, 3)
        writer.write(img)
    writer.release()
    return path


def listening(port: int) -> bool:
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            parts = line.split()
            if int(parts[1].rsplit(":", 1)[1], 16) == port and parts[3] == LISTEN_STATE:
                return True
    return False


def rss_kib(pid: int | None = None) -> int:
    """Resident set size of a process (default: this one), KiB."""
    status = Path(f"/proc/{pid or os.getpid()}/status").read_text()
    for line in status.splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise RuntimeError("no VmRSS in /proc/PID/status")


class CameraServer:
    def __init__(self, clip: Path, port: int | None = None, codec: str = "mjpeg") -> None:
        self.clip = clip
        self.port = port or free_port()
        self.codec = codec
        self.proc: subprocess.Popen[bytes] | None = None

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}/cam"

    def start(self, timeout_s: float = 30.0) -> float:
        """Start ffmpeg; returns the monotonic time at which its port was seen listening."""
        self.proc = subprocess.Popen(
            [
                "ffmpeg",
                "-nostdin",
                "-loglevel",
                "quiet",
                "-re",
                "-stream_loop",
                "-1",
                "-i",
                str(self.clip),
                "-c:v",
                self.codec,
                "-q:v",
                "5",
                "-f",
                "mpjpeg",
                "-listen",
                "1",
                self.url,
            ],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        end = time.monotonic() + timeout_s
        while not listening(self.port):
            if self.proc.poll() is not None:
                raise RuntimeError(f"ffmpeg camera exited with {self.proc.returncode}")
            if time.monotonic() > end:
                raise RuntimeError(f"ffmpeg camera not listening on {self.port}")
            time.sleep(0.005)
        return time.monotonic()

    def kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)
        self.proc = None


@dataclass(frozen=True)
class CycleStats:
    """Figures of a kill/restore run (seconds, KiB)."""

    cycles: int
    recoveries_s: list[float]
    longest_read_s: float
    rss_kib: list[int]
    opens: int
    open_failures: int
    abandoned_reads: int

    def summary(self) -> str:
        r = np.array(self.recoveries_s)
        return (
            f"{self.cycles} kills: recovery after restart p50 {np.median(r):.2f} s, "
            f"p99 {np.percentile(r, 99):.2f} s, max {r.max():.2f} s; longest read "
            f"{self.longest_read_s * 1e3:.0f} ms; RSS after cycle 1 {self.rss_kib[0]} KiB, "
            f"after cycle {self.cycles} {self.rss_kib[-1]} KiB "
            f"({self.rss_kib[-1] - self.rss_kib[0]:+d} KiB); opens {self.opens}, "
            f"open failures {self.open_failures}, abandoned reads {self.abandoned_reads}"
        )


class Camera(Protocol):
    @property
    def url(self) -> str: ...

    def start(self) -> float: ...

    def kill(self) -> None: ...


def kill_restore_cycles(cam: Camera, cycles: int, seed: int = 11) -> CycleStats:
    """Read a network camera through LiveSource, kill/restore it `cycles` times (dead
    0.35-0.7 s each time); time every read and every recovery after restart."""
    rng = np.random.default_rng(seed)
    recoveries: list[float] = []
    rss: list[int] = []
    longest = 0.0
    src = LiveSource(
        lambda: open_source(cam.url),
        name="ipcam",
        read_deadline_s=0.25,
        retry_initial_s=0.05,
        retry_max_s=0.4,
        hang_s=1.0,
        stale_after_s=0.3,
    )

    def timed_read() -> bool:
        nonlocal longest
        t0 = time.monotonic()
        try:
            ok = src.read() is not None
        except SourceError:
            ok = False
        longest = max(longest, time.monotonic() - t0)
        return ok

    cam.start()
    try:
        with src:
            end = time.monotonic() + 20
            while not timed_read():
                if time.monotonic() > end:
                    raise RuntimeError("no first frame from the camera")
            for cycle in range(cycles):
                for _ in range(5):
                    timed_read()
                cam.kill()
                dead_until = time.monotonic() + float(rng.uniform(0.35, 0.7))
                while time.monotonic() < dead_until:
                    timed_read()
                if src.health().healthy:
                    raise RuntimeError(f"cycle {cycle}: still healthy with the camera dead")
                t_listen = cam.start()
                while not timed_read():
                    if time.monotonic() - t_listen > 10:
                        raise RuntimeError(f"cycle {cycle}: no recovery within 10 s")
                recoveries.append(time.monotonic() - t_listen)
                rss.append(rss_kib())
            h = src.health()
    finally:
        cam.kill()
    return CycleStats(cycles, recoveries, longest, rss, h.opens, h.open_failures, h.abandoned_reads)
