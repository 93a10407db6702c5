"""Frame sources: video files, image folders, V4L2 devices and RTSP/HTTP streams.

All implement service.adapters.source.FrameSource and are context managers. Files carry the
container's timestamps (image folders: a sidecar CSV or a given fps); live sources stamp each
frame with a monotonic clock at grab (the clock is a parameter, so tests can pass their own).

Corrupt frames: a frame that fails to decode (or comes back with another size) is counted in
`corrupt_frames` and skipped. A video file whose tail is truncated ends early: the source
stops after MAX_CONSECUTIVE_FAILURES failed reads and reports the missing frames in
`missing_frames` (container frame count minus frames decoded); those are included in
`corrupt_frames` too.
"""

from __future__ import annotations

import csv
import logging
import math
import queue
import threading
import time
from collections.abc import Callable
from pathlib import Path
from types import TracebackType
from typing import Protocol, Self

import cv2
import numpy as np

from service.errors import InputError, SourceError
from service.frame import Frame

log = logging.getLogger(__name__)

MAX_CONSECUTIVE_FAILURES = 25
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm")
SIDECAR_NAME = "timestamps.csv"
LIVE_TIMEOUT_MS = 5000


U8Image = np.ndarray[tuple[int, ...], np.dtype[np.uint8]]


def _u8(image: object) -> np.ndarray[tuple[int, ...], np.dtype[np.uint8]] | None:
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.size == 0:
        return None
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim == 3 and image.shape[2] == 4:
        image = image[:, :, :3]
    if image.ndim not in (2, 3):
        return None
    return np.ascontiguousarray(image)


class _SourceBase:
    """What every source here shares: the FrameSource properties and the context manager.

    Subclasses set `_size_wh`, `_fps` (0.0 or non-finite = unknown) and `_corrupt`.
    """

    _size_wh: tuple[int, int]
    _fps: float
    _corrupt: int

    @property
    def size_wh(self) -> tuple[int, int]:
        return self._size_wh

    @property
    def nominal_fps(self) -> float:
        return self._fps if math.isfinite(self._fps) and self._fps > 0 else 0.0

    @property
    def corrupt_frames(self) -> int:
        return self._corrupt

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:  # pragma: no cover - overridden
        raise NotImplementedError


class VideoFileSource(_SourceBase):
    """A video file decoded by OpenCV's FFmpeg backend (mp4v, H.264, H.265, MJPEG, ...).

    t_capture_s is the container timestamp of each frame (CAP_PROP_POS_MSEC); when the
    container gives none, seq / nominal_fps.
    """

    def __init__(self, path: str | Path) -> None:
        p = Path(path)
        if not p.is_file():
            raise InputError(f"video file not found: {p}")
        self._path = p
        self._cap = cv2.VideoCapture(str(p), cv2.CAP_FFMPEG)
        if not self._cap.isOpened():
            self._cap.release()
            raise InputError(f"video file {p} cannot be opened as a video (OpenCV/FFmpeg)")
        ok, first = self._cap.read()
        img = _u8(first) if ok else None
        if img is None:
            self._cap.release()
            raise InputError(f"video file {p} has no decodable frame")
        self._pending: Frame | None = Frame(img, self._timestamp(0), 0)
        self._size_wh = (int(img.shape[1]), int(img.shape[0]))
        self._fps = float(self._cap.get(cv2.CAP_PROP_FPS) or 0.0)
        count = int(self._cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        self._expected = max(count, 0)
        self._seq = 1
        self._corrupt = 0
        self._ended = False
        self._missing = 0

    @property
    def expected_frames(self) -> int:
        """Frame count the container claims (0 when unknown)."""
        return self._expected

    @property
    def missing_frames(self) -> int:
        """Of corrupt_frames, those missing at the end (a truncated tail)."""
        return self._missing

    def _timestamp(self, seq: int) -> float:
        ms = float(self._cap.get(cv2.CAP_PROP_POS_MSEC))
        if seq > 0 and ms <= 0.0 and self.nominal_fps > 0:
            return seq / self.nominal_fps
        return ms / 1000.0

    def read(self) -> Frame | None:
        if self._pending is not None:
            f, self._pending = self._pending, None
            return f
        if self._ended:
            return None
        failures = 0
        last_pos = -1
        while True:
            ok, image = self._cap.read()
            img = _u8(image) if ok else None
            if img is not None and (img.shape[1], img.shape[0]) == self._size_wh:
                frame = Frame(img, self._timestamp(self._seq), self._seq)
                self._seq += 1
                return frame
            pos = int(self._cap.get(cv2.CAP_PROP_POS_FRAMES) or 0)
            failures += 1
            if ok:
                # Decoded, but not a usable image of the stream's size: skip it.
                self._corrupt += 1
                log.warning("skipping frame with unexpected shape at position %d", pos)
            elif pos > last_pos and pos < self._expected and failures < MAX_CONSECUTIVE_FAILURES:
                # The decoder moved past a frame it could not decode: skip it.
                self._corrupt += 1
                log.warning("skipping undecodable frame at position %d", pos)
            else:
                self._end()
                return None
            last_pos = pos
            if failures >= MAX_CONSECUTIVE_FAILURES:
                self._end()
                return None

    def _end(self) -> None:
        """Stop; frames the container claims but never delivered count as corrupt."""
        self._ended = True
        missing = max(0, self._expected - self._seq - self._corrupt)
        if missing:
            log.warning("video ends %d frames before its container's frame count", missing)
        self._missing = missing
        self._corrupt += missing

    def close(self) -> None:
        self._cap.release()


class ImageFolderSource(_SourceBase):
    """A folder of images, sorted by name.

    Timestamps: from a sidecar CSV (`timestamps.csv` in the folder, or `timestamps_csv`) with
    columns `filename,time_s`, else seq / fps. One of the two is required.
    """

    def __init__(
        self, folder: str | Path, fps: float | None = None, timestamps_csv: str | Path | None = None
    ) -> None:
        d = Path(folder)
        if not d.is_dir():
            raise InputError(f"image folder not found: {d}")
        self._files = sorted(p for p in d.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not self._files:
            raise InputError(f"image folder {d} holds no images ({', '.join(IMAGE_SUFFIXES)})")
        side = Path(timestamps_csv) if timestamps_csv is not None else d / SIDECAR_NAME
        self._times: dict[str, float] | None = None
        if side.is_file():
            self._times = _read_sidecar(side)
        elif timestamps_csv is not None:
            raise InputError(f"timestamps file not found: {side}")
        if self._times is None and not (fps is not None and math.isfinite(fps) and fps > 0):
            raise InputError(
                f"image folder {d} needs a sidecar {SIDECAR_NAME} (filename,time_s) or fps > 0"
            )
        self._fps = float(fps) if fps else 0.0
        self._i = 0
        self._seq = 0
        self._corrupt = 0
        first = None
        while first is None and self._i < len(self._files):
            first = self._load(self._files[self._i])
            if first is None:
                self._corrupt += 1
                self._i += 1
        if first is None:
            raise InputError(f"image folder {d}: no image could be decoded")
        self._size_wh = (int(first.shape[1]), int(first.shape[0]))

    @property
    def expected_frames(self) -> int:
        return len(self._files)

    @staticmethod
    def _load(p: Path) -> np.ndarray[tuple[int, ...], np.dtype[np.uint8]] | None:
        return _u8(cv2.imread(str(p), cv2.IMREAD_UNCHANGED))

    def read(self) -> Frame | None:
        while self._i < len(self._files):
            p = self._files[self._i]
            self._i += 1
            img = self._load(p)
            if img is None or (img.shape[1], img.shape[0]) != self._size_wh:
                self._corrupt += 1
                log.warning("skipping unreadable image %s", p.name)
                continue
            if self._times is not None:
                if p.name not in self._times:
                    raise InputError(f"timestamps file has no row for image {p.name}")
                t = self._times[p.name]
            else:
                t = (self._i - 1) / self._fps
            frame = Frame(img, t, self._seq)
            self._seq += 1
            return frame
        return None

    def close(self) -> None:
        self._files = []


def _read_sidecar(path: Path) -> dict[str, float]:
    out: dict[str, float] = {}
    with path.open(newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        if reader.fieldnames is None or not {"filename", "time_s"} <= set(reader.fieldnames):
            raise InputError(f"timestamps file {path} needs columns filename,time_s")
        for row in reader:
            try:
                out[row["filename"]] = float(row["time_s"])
            except (TypeError, ValueError) as exc:
                raise InputError(
                    f"timestamps file {path}: time_s must be a number, got {row['time_s']!r}"
                ) from exc
    return out


class LiveCaptureSource(_SourceBase):
    """A live camera: a V4L2 device index or an RTSP/HTTP URL (FFmpeg backend).

    t_capture_s is clock() at grab (monotonic by default). A read that fails raises
    SourceError (OpenCV's own read timeout bounds the wait); it never returns None.
    """

    def __init__(self, target: int | str, clock: Callable[[], float] = time.monotonic) -> None:
        self._clock = clock
        self._name = f"/dev/video{target}" if isinstance(target, int) else str(target)
        if isinstance(target, int):
            cap = cv2.VideoCapture(target, cv2.CAP_V4L2)
        else:
            params = [
                cv2.CAP_PROP_OPEN_TIMEOUT_MSEC,
                LIVE_TIMEOUT_MS,
                cv2.CAP_PROP_READ_TIMEOUT_MSEC,
                LIVE_TIMEOUT_MS,
            ]
            cap = cv2.VideoCapture(target, cv2.CAP_FFMPEG, params)
        if not cap.isOpened():
            cap.release()
            raise SourceError(f"camera {self._name} cannot be opened")
        self._cap = cap
        self._seq = 0
        self._corrupt = 0
        w = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH) or 0)
        h = int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT) or 0)
        self._size_wh = (w, h)
        fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
        self._fps = fps if math.isfinite(fps) and 0 < fps < 1000 else 0.0

    def read(self) -> Frame | None:
        for _ in range(MAX_CONSECUTIVE_FAILURES):
            if not self._cap.grab():
                raise SourceError(f"camera {self._name}: no frame within the read timeout")
            t = self._clock()
            ok, image = self._cap.retrieve()
            img = _u8(image) if ok else None
            if img is None or (self._size_wh != (0, 0) and img.shape[1::-1] != self._size_wh):
                self._corrupt += 1
                continue
            self._size_wh = (int(img.shape[1]), int(img.shape[0]))
            frame = Frame(img, t, self._seq)
            self._seq += 1
            return frame
        raise SourceError(f"camera {self._name}: {MAX_CONSECUTIVE_FAILURES} bad frames in a row")

    def close(self) -> None:
        self._cap.release()


FileOrLiveSource = VideoFileSource | ImageFolderSource | LiveCaptureSource

# Frames decoded ahead of the consumer (each a full image: ~2.8 MB at 720p BGR).
READ_AHEAD_FRAMES = 4
# How often a blocked reader thread looks whether it was told to stop, seconds.
_STOP_POLL_S = 0.05


class _FiniteSource(Protocol):
    """What ReadAheadSource needs from the source it wraps."""

    @property
    def size_wh(self) -> tuple[int, int]: ...

    @property
    def nominal_fps(self) -> float: ...

    @property
    def corrupt_frames(self) -> int: ...

    @property
    def expected_frames(self) -> int: ...

    def read(self) -> Frame | None: ...


class ReadAheadSource:
    """Decodes the next frames of a file source in a thread while the caller works on the
    current one (OpenCV's decoder releases the GIL, so decode and the core overlap on two
    cores).

    convert: applied to each image in the thread (for example the chain's own BGR -> grey
    conversion, which then leaves the caller's thread: each frame's image is a pure function
    of the decoded one, so what comes out never depends on timing). sign: the frozen-frame
    guard's signature of each (converted) image, taken in the thread too, while the image is
    still in the cache (Frame.signature; ~0.05 ms a 720p frame there, ~0.2 ms in the chain's
    thread later).

    Frames come out exactly as the wrapped source gives them (their images converted), in
    order; its end (None) and
    any exception it raises reach the caller after the frames decoded before them. The
    wrapped source is only read from the thread once this object exists: ask it for
    size_wh and the like before. corrupt_frames / missing_frames are final once read()
    has returned None (the thread has then finished). close() stops the thread; it does not
    close the wrapped source (its own context manager does).
    """

    def __init__(
        self,
        src: _FiniteSource,
        depth: int = READ_AHEAD_FRAMES,
        convert: Callable[[U8Image], U8Image] | None = None,
        sign: Callable[[U8Image], bytes] | None = None,
    ) -> None:
        self._src = src
        self._convert = convert
        self._sign = sign
        self._queue: queue.Queue[Frame | BaseException | None] = queue.Queue(max(1, depth))
        self._stop = threading.Event()
        self._finished = False
        self._thread = threading.Thread(target=self._decode, name="read-ahead", daemon=True)
        self._thread.start()

    @property
    def size_wh(self) -> tuple[int, int]:
        return self._src.size_wh

    @property
    def nominal_fps(self) -> float:
        return self._src.nominal_fps

    @property
    def corrupt_frames(self) -> int:
        return self._src.corrupt_frames

    @property
    def expected_frames(self) -> int:
        return self._src.expected_frames

    def _decode(self) -> None:
        item: Frame | BaseException | None = None
        try:
            while not self._stop.is_set():
                item = self._src.read()
                if item is not None and (self._convert is not None or self._sign is not None):
                    item = self._prepared(item)
                if not self._put(item) or item is None:
                    return
        except BaseException as exc:  # handed to the consumer, raised there
            self._put(exc)

    def _prepared(self, frame: Frame) -> Frame:
        """The frame with its image converted and signed (convert, sign), in the thread."""
        image = frame.image if self._convert is None else self._convert(frame.image)
        signature = None if self._sign is None else self._sign(image)
        return Frame(image, frame.t_capture_s, frame.seq, signature)

    def _put(self, item: Frame | BaseException | None) -> bool:
        while not self._stop.is_set():
            try:
                self._queue.put(item, timeout=_STOP_POLL_S)
            except queue.Full:
                continue
            return True
        return False

    def read(self) -> Frame | None:
        if self._finished:
            return None
        item = self._queue.get()
        if isinstance(item, Frame):
            return item
        self._finished = True
        self._thread.join()
        if item is None:
            return None
        raise item

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self._finished = True

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def open_source(spec: str, fps: float | None = None) -> FileOrLiveSource:
    """A source from a user's string: device index, rtsp/http(s) URL, image folder or file."""
    if spec.isdigit():
        return LiveCaptureSource(int(spec))
    if spec.lower().startswith(("rtsp://", "rtsps://", "http://", "https://")):
        return LiveCaptureSource(spec)
    if Path(spec).is_dir():
        return ImageFolderSource(spec, fps=fps)
    return VideoFileSource(spec)
