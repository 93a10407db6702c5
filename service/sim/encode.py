"""Video encoders for simulated frames: the codec a user's camera would use.

One place for every way the simulator writes video (`runway-tracker simulate --codec`,
bench/bench_codecs.py, bench/bench_tracking.py):

| codec | file       | how                                                              |
|-------|------------|------------------------------------------------------------------|
| mp4v  | video.mp4  | cv2.VideoWriter, MPEG-4 Part 2 (OpenCV 5's FFmpeg writer ignores  |
|       |            | bit rate and quality: ~1.4 Mbit/s at 720p30)                     |
| mjpeg | video.avi  | cv2.VideoWriter, Motion JPEG at OpenCV's default quality (in an   |
|       |            | .mp4 OpenCV would label the MJPEG stream 'mp4v', so AVI)         |
| h264  | video.mp4  | ffmpeg CLI, libx264, constant bit rate, 2 s GOP, yuv420p          |
| h265  | video.mp4  | ffmpeg CLI, libx265, the same rate control                        |
| ffv1  | video.avi  | ffmpeg CLI, FFV1 lossless, bgr0 (every BGR value kept exactly)    |

The ffmpeg encoders get raw RGB frames on a pipe and run ONE encoder thread: threaded rate
control made x264/x265 files (and the chain's figures on them) differ from run to run, a
single thread gives the same bytes for the same frames. AVI for FFV1 because its frame
times are exact multiples of 1/fps (a Matroska file rounds them to milliseconds).

Missing ffmpeg or encoder -> InputError naming what is missing (exit 2 in the CLI).
"""

from __future__ import annotations

import collections
import contextlib
import logging
import shutil
import subprocess
import threading
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Protocol

import cv2
import numpy as np

from service.errors import InputError

log = logging.getLogger(__name__)

CODECS = ("mp4v", "mjpeg", "h264", "h265", "ffv1")
# Codecs whose bit rate is a parameter, and its default (Mbit/s): a 720p30 IP camera's
# "medium" H.264 / H.265 setting.
DEFAULT_BITRATE_MBPS = {"h264": 4.0, "h265": 4.0}
FILE_NAMES = {
    "mp4v": "video.mp4",
    "mjpeg": "video.avi",
    "h264": "video.mp4",
    "h265": "video.mp4",
    "ffv1": "video.avi",
}
_FOURCC = {"mp4v": "mp4v", "mjpeg": "MJPG"}
_FFMPEG_ENCODER = {"h264": "libx264", "h265": "libx265", "ffv1": "ffv1"}
GOP_S = 2.0  # key-frame interval of the rate-controlled codecs, seconds


@dataclass(frozen=True, slots=True)
class VideoSpec:
    """What to write: codec (one of CODECS), bitrate_mbps (None for the codecs without one)."""

    codec: str = "mp4v"
    bitrate_mbps: float | None = None

    @property
    def file_name(self) -> str:
        return FILE_NAMES[self.codec]


def video_spec(codec: str = "mp4v", bitrate_mbps: float | None = None) -> VideoSpec:
    """Check codec and bit rate; the h264/h265 default rate when none is given."""
    if codec not in CODECS:
        raise InputError(f"unknown codec {codec!r}: expected one of {', '.join(CODECS)}")
    if codec not in DEFAULT_BITRATE_MBPS:
        if bitrate_mbps is not None:
            raise InputError(
                f"--bitrate-mbps applies to {' and '.join(DEFAULT_BITRATE_MBPS)} only, not to "
                f"{codec} (OpenCV's mp4v/MJPEG writers take no bit rate; ffv1 is lossless)"
            )
        return VideoSpec(codec, None)
    rate = DEFAULT_BITRATE_MBPS[codec] if bitrate_mbps is None else float(bitrate_mbps)
    if not (0.05 <= rate <= 200.0):
        raise InputError(f"--bitrate-mbps must be within 0.05..200 Mbit/s, got {rate:g}")
    return VideoSpec(codec, rate)


class VideoEncoder(Protocol):
    """Frames in (H, W, 3) uint8 BGR, of the size given when it was opened."""

    def write(self, img: np.ndarray) -> None: ...

    def close(self) -> None: ...


class _OpenCvEncoder:
    def __init__(self, path: Path, fourcc: str, fps: float, size_wh: tuple[int, int]) -> None:
        self._w = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*fourcc), fps, size_wh)
        if not self._w.isOpened():
            self._w.release()
            raise InputError(f"cannot open {path} for writing with OpenCV's {fourcc} codec")

    def write(self, img: np.ndarray) -> None:
        self._w.write(img)

    def close(self) -> None:
        self._w.release()


def ffmpeg_command(
    exe: str, out: Path, spec: VideoSpec, fps: float, size_wh: tuple[int, int]
) -> list[str]:
    """ffmpeg's arguments: raw rgb24 frames on stdin -> `out` in spec's codec.

    RGB, not BGR, on the pipe: it is what ffmpeg decodes a PNG to, and swscale's rgb24 and
    bgr24 -> yuv420p paths round differently, so the same frames piped as RGB give the
    same H.264 stream as `ffmpeg -i %05d.png` (bench_codecs' encodes before this module).
    """
    w, h = size_wh
    cmd = [exe, "-hide_banner", "-nostdin", "-loglevel", "error", "-y",
           "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w}x{h}", "-framerate", f"{fps:g}",
           "-i", "pipe:0", "-c:v", _FFMPEG_ENCODER[spec.codec], "-threads", "1"]  # fmt: skip
    if spec.codec == "ffv1":
        return [*cmd, "-level", "3", "-pix_fmt", "bgr0", str(out)]
    assert spec.bitrate_mbps is not None
    rate = f"{spec.bitrate_mbps:g}M"
    cmd += ["-preset", "veryfast", "-b:v", rate, "-maxrate", rate,
            "-bufsize", f"{2 * spec.bitrate_mbps:g}M", "-g", str(round(GOP_S * fps)),
            "-pix_fmt", "yuv420p"]  # fmt: skip
    if spec.codec == "h265":
        cmd += ["-x265-params", "log-level=error:pools=none:frame-threads=1"]
    return [*cmd, str(out)]


def _check_ffmpeg(spec: VideoSpec) -> str:
    """The ffmpeg executable, or InputError naming what is missing."""
    exe = shutil.which("ffmpeg")
    if exe is None:
        raise InputError(
            f"--codec {spec.codec} needs the ffmpeg command-line tool, which is not on PATH "
            "(install ffmpeg, or use --codec mp4v or mjpeg)"
        )
    encoder = _FFMPEG_ENCODER[spec.codec]
    res = subprocess.run(
        [exe, "-hide_banner", "-nostdin", "-h", f"encoder={encoder}"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    if res.returncode != 0 or f"Encoder {encoder}" not in res.stdout:
        raise InputError(
            f"--codec {spec.codec} needs ffmpeg's {encoder} encoder, which {exe} does not have"
        )
    return exe


class _FfmpegEncoder:
    def __init__(self, path: Path, spec: VideoSpec, fps: float, size_wh: tuple[int, int]) -> None:
        exe = _check_ffmpeg(spec)
        self._path, self._spec, self._size_wh = path, spec, size_wh
        self._proc = subprocess.Popen(
            ffmpeg_command(exe, path, spec, fps, size_wh),
            stdin=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        # stderr drained by a thread: a chatty encoder can never block on a full pipe
        self._err_tail: collections.deque[bytes] = collections.deque(maxlen=20)
        self._drain = threading.Thread(target=self._read_stderr, daemon=True)
        self._drain.start()
        self._closed = False

    def _read_stderr(self) -> None:
        assert self._proc.stderr is not None
        for line in self._proc.stderr:
            if line.strip():
                self._err_tail.append(line)

    def _failure(self) -> InputError:
        self._drain.join(timeout=5.0)
        lines = [b.decode("utf-8", "replace").strip() for b in self._err_tail]
        why = lines[-1] if lines else f"exit status {self._proc.returncode}"
        return InputError(f"ffmpeg could not write {self._path} with {self._spec.codec}: {why}")

    def write(self, img: np.ndarray) -> None:
        w, h = self._size_wh
        if img.shape != (h, w, 3) or img.dtype != np.uint8:
            raise ValueError(f"expected a ({h}, {w}, 3) uint8 frame, got {img.shape} {img.dtype}")
        assert self._proc.stdin is not None
        try:
            self._proc.stdin.write(cv2.cvtColor(img, cv2.COLOR_BGR2RGB).tobytes())
        except BrokenPipeError:
            self._proc.wait()
            raise self._failure() from None

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        assert self._proc.stdin is not None
        with contextlib.suppress(BrokenPipeError):
            self._proc.stdin.close()
        code = self._proc.wait()
        if code != 0:
            raise self._failure()
        self._drain.join(timeout=5.0)


class VideoWriter:
    """Context manager: `with VideoWriter(path, spec, fps, (w, h)) as vw: vw.write(img)`.

    The file is complete when the block ends; an ffmpeg failure raises InputError there.
    """

    def __init__(self, path: Path, spec: VideoSpec, fps: float, size_wh: tuple[int, int]):
        self.path = path
        self.spec = spec
        self._enc: VideoEncoder
        if spec.codec in _FOURCC:
            self._enc = _OpenCvEncoder(path, _FOURCC[spec.codec], fps, size_wh)
        else:
            self._enc = _FfmpegEncoder(path, spec, fps, size_wh)
        log.debug("writing %s (%s)", path, spec)

    def write(self, img: np.ndarray) -> None:
        """img (H, W, 3) uint8 BGR."""
        self._enc.write(img)

    def close(self) -> None:
        self._enc.close()

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.close()
            return
        try:  # the error already raised is the one to report
            self.close()
        except InputError as close_exc:
            log.warning("closing %s after an error: %s", self.path, close_exc)
