"""A live-source wrapper that keeps a camera usable for days of running.

`LiveSource(opener, ...)` wraps any FrameSource factory (an RTSP/HTTP URL, a V4L2 device, a
video file played in real time, the simulated camera) and gives the station's worker thread a
source that never blocks it for long:

- every `read()` has a deadline (`read_deadline_s`): no frame in time raises SourceError;
- a capture thread owns the inner source; when it dies (error, end of stream, a read stuck
  longer than `hang_s`) it is closed and reopened with capped exponential backoff
  (`retry_initial_s` doubling up to `retry_max_s`); a stuck read is abandoned to its thread
  (OpenCV cannot interrupt a blocked read) and a fresh connection is opened beside it;
- only the newest frame is kept, so a slow consumer sees fresh frames, not a growing queue
  (dropped frames are counted);
- each frame is stamped when the inner read returns, on the monotonic clock, with a sequence
  number that keeps increasing across reconnects (the track filter needs monotonic time);
  with `inner_stamps` (a source that stamps its frames on this same clock at exposure, as
  the simulated camera does) the inner stamp is kept whenever it is plausible: not in the
  future and after the previous frame's (else the arrival time is used);
- health comes from frames actually arriving (`health().healthy` is False once no frame has
  arrived for `stale_after_s`), never from a thread or process being alive.

This is the one extra thread beside the pipeline worker: a blocking camera read must not stall
the chain (ARCHITECTURE.md: add threads only where they earn their keep).
"""

from __future__ import annotations

import collections
import logging
import re
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from types import TracebackType
from typing import Self

from service.adapters.source import FrameSource
from service.errors import SourceError
from service.frame import Frame

log = logging.getLogger(__name__)

_USERINFO_RE = re.compile(r"([A-Za-z][A-Za-z0-9+.-]*://)[^/@\s]+@")

MAX_ABANDONED_THREADS = 4  # stuck reads left behind before we stop opening new connections
_FPS_WINDOW_S = 2.0


def redact(text: str) -> str:
    """Hide the user:password of any URL in text (camera URLs often carry credentials)."""
    return _USERINFO_RE.sub(r"\1***@", text)


@dataclass(frozen=True, slots=True)
class LiveHealth:
    """What the station knows about its camera, from frames arriving.

    last_frame_age_s: seconds since the newest frame arrived (None before the first).
    fps: frames per second that arrived over the last 2 s.
    """

    name: str
    healthy: bool
    connected: bool
    ended: bool
    frames: int
    dropped_frames: int
    corrupt_frames: int
    opens: int
    open_failures: int
    disconnects: int
    abandoned_reads: int
    deadline_misses: int
    last_frame_age_s: float | None
    fps: float
    nominal_fps: float
    size_wh: tuple[int, int]
    last_error: str | None


class LiveSource:
    """FrameSource wrapper with read deadline, reconnect and health (see module docstring).

    opener: returns a new, not yet entered FrameSource each call (raises on failure).
    pace_fps: > 0 releases frames no faster than this (a file played as a live camera).
    loop: a finite stream that ends is reopened from its start instead of ending.
    clock: monotonic seconds; frames are stamped with it.
    inner_stamps: the inner source's stamps are on `clock` already (exposure instants): keep
    them when plausible (see the module docstring).
    """

    def __init__(
        self,
        opener: Callable[[], FrameSource],
        *,
        name: str = "camera",
        read_deadline_s: float = 0.25,
        retry_initial_s: float = 0.05,
        retry_max_s: float = 0.5,
        hang_s: float = 1.5,
        stale_after_s: float = 1.0,
        pace_fps: float = 0.0,
        loop: bool = False,
        clock: Callable[[], float] = time.monotonic,
        inner_stamps: bool = False,
    ) -> None:
        if read_deadline_s <= 0 or retry_initial_s <= 0 or retry_max_s < retry_initial_s:
            raise SourceError(
                "LiveSource needs read_deadline_s > 0 and 0 < retry_initial_s <= retry_max_s, "
                f"got {read_deadline_s}, {retry_initial_s}, {retry_max_s}"
            )
        self._opener = opener
        self._name = redact(name)
        self._deadline_s = read_deadline_s
        self._retry_initial_s = retry_initial_s
        self._retry_max_s = retry_max_s
        self._hang_s = hang_s
        self._stale_after_s = stale_after_s
        self._pace_fps = pace_fps
        self._loop = loop
        self._clock = clock
        self._inner_stamps = inner_stamps
        self._last_stamp_s: float | None = None

        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._gen = 0
        self._thread: threading.Thread | None = None
        self._abandoned: list[threading.Thread] = []
        self._latest: Frame | None = None
        self._seq = 0
        self._ended = False
        self._connected = False
        self._read_started_s: float | None = None
        self._arrivals: collections.deque[float] = collections.deque(maxlen=512)
        self._last_arrival_s: float | None = None
        self._frames = 0
        self._dropped = 0
        self._corrupt_base = 0
        self._corrupt_current = 0
        self._opens = 0
        self._open_failures = 0
        self._disconnects = 0
        self._abandoned_reads = 0
        self._deadline_misses = 0
        self._size_wh = (0, 0)
        self._nominal_fps = 0.0
        self._last_error: str | None = None

    # -- FrameSource -------------------------------------------------------------------------
    @property
    def size_wh(self) -> tuple[int, int]:
        return self._size_wh

    @property
    def nominal_fps(self) -> float:
        return self._pace_fps or self._nominal_fps

    @property
    def corrupt_frames(self) -> int:
        return self._corrupt_base + self._corrupt_current

    def __enter__(self) -> Self:
        self._stop.clear()
        self._start_thread()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        self._stop.set()
        with self._cond:
            self._gen += 1
            self._cond.notify_all()
        t = self._thread
        if t is not None:
            t.join(timeout=self._hang_s + 1.0)
            if t.is_alive():
                log.warning("%s: capture thread still blocked at close; left behind", self._name)
        self._thread = None

    def read(self) -> Frame | None:
        """The next new frame; SourceError when none arrives within read_deadline_s.

        None only when the stream ended and loop is False.
        """
        end = self._clock() + self._deadline_s
        with self._cond:
            while self._latest is None:
                if self._ended:
                    return None
                remaining = end - self._clock()
                if remaining <= 0:
                    break
                self._cond.wait(remaining)
            frame = self._latest
            self._latest = None
        if frame is not None:
            return frame
        self._deadline_misses += 1
        self._maybe_abandon_stuck_read()
        raise SourceError(
            f"{self._name}: no frame within {self._deadline_s:.3f} s"
            + (f" (last error: {self._last_error})" if self._last_error else "")
        )

    # -- health --------------------------------------------------------------------------
    def health(self) -> LiveHealth:
        now = self._clock()
        with self._cond:
            last = self._last_arrival_s
            recent = sum(1 for t in self._arrivals if now - t <= _FPS_WINDOW_S)
            age = None if last is None else max(0.0, now - last)
            return LiveHealth(
                name=self._name,
                healthy=age is not None and age <= self._stale_after_s,
                connected=self._connected,
                ended=self._ended,
                frames=self._frames,
                dropped_frames=self._dropped,
                corrupt_frames=self.corrupt_frames,
                opens=self._opens,
                open_failures=self._open_failures,
                disconnects=self._disconnects,
                abandoned_reads=self._abandoned_reads,
                deadline_misses=self._deadline_misses,
                last_frame_age_s=age,
                fps=recent / _FPS_WINDOW_S,
                nominal_fps=self.nominal_fps,
                size_wh=self._size_wh,
                last_error=self._last_error,
            )

    # -- capture thread ------------------------------------------------------------------
    def _start_thread(self) -> None:
        with self._cond:
            gen = self._gen
        t = threading.Thread(
            target=self._capture, args=(gen,), name=f"capture-{self._name}-{gen}", daemon=True
        )
        self._thread = t
        t.start()

    def _maybe_abandon_stuck_read(self) -> None:
        started = self._read_started_s
        if started is None or self._clock() - started < self._hang_s or self._stop.is_set():
            return
        self._abandoned = [t for t in self._abandoned if t.is_alive()]
        if len(self._abandoned) >= MAX_ABANDONED_THREADS:
            return
        log.warning("%s: read blocked %.1f s; opening a new connection", self._name, self._hang_s)
        with self._cond:
            self._gen += 1
            self._connected = False
            self._read_started_s = None
        self._abandoned_reads += 1
        if self._thread is not None:
            self._abandoned.append(self._thread)
        self._start_thread()

    def _current(self, gen: int) -> bool:
        return gen == self._gen and not self._stop.is_set()

    def _capture(self, gen: int) -> None:
        backoff = self._retry_initial_s
        while self._current(gen):
            try:
                src = self._opener()
                src.__enter__()
            except Exception as exc:  # any failure to open is retried; say why
                self._open_failures += 1
                self._last_error = redact(f"open failed: {exc}")
                log.info("%s: %s; retry in %.2f s", self._name, self._last_error, backoff)
                self._stop.wait(backoff)
                backoff = min(2.0 * backoff, self._retry_max_s)
                continue
            reopen_now = False
            try:
                reopen_now, got_frames = self._pump(gen, src)
                if got_frames:
                    backoff = self._retry_initial_s
            except Exception as exc:  # a dying source raises anything; reopen it
                self._last_error = redact(f"read failed: {exc}")
                log.info("%s: %s", self._name, self._last_error)
            finally:
                with self._cond:
                    if gen == self._gen:
                        self._connected = False
                        self._read_started_s = None
                self._corrupt_base += src.corrupt_frames
                self._corrupt_current = 0
                try:
                    src.__exit__(None, None, None)
                except Exception as exc:
                    log.debug("%s: close failed: %s", self._name, exc)
            if not self._current(gen) or self._ended:
                return
            self._disconnects += 1
            if not reopen_now:
                self._stop.wait(backoff)
                backoff = min(2.0 * backoff, self._retry_max_s)

    def _pump(self, gen: int, src: FrameSource) -> tuple[bool, bool]:
        """Read frames until the source fails or ends.

        Returns (reopen_now, got_frames): reopen_now when a looping stream reached its end.
        """
        got = False
        with self._cond:
            if gen != self._gen:
                return False, got
            self._opens += 1
            self._connected = True
            self._nominal_fps = float(src.nominal_fps)
        pace_t0: float | None = None
        n_paced = 0
        while self._current(gen):
            self._read_started_s = self._clock()
            frame = src.read()
            self._read_started_s = None
            if not self._current(gen):
                return False, got
            self._corrupt_current = src.corrupt_frames
            if frame is None:
                if self._loop and got:
                    return True, got
                if self._loop:
                    self._last_error = "source ended before its first frame"
                    return False, got
                with self._cond:
                    self._ended = True
                    self._cond.notify_all()
                return False, got
            if self._pace_fps > 0:
                now = self._clock()
                if pace_t0 is None:
                    pace_t0 = now
                due = pace_t0 + n_paced / self._pace_fps
                n_paced += 1
                if due > now:
                    self._stop.wait(due - now)
                elif now - due > 1.0:  # fell far behind (machine stalled): restart pacing
                    pace_t0, n_paced = now, 1
            self._publish(gen, frame)
            got = True
        return False, got

    def _publish(self, gen: int, frame: Frame) -> None:
        t = self._clock()
        with self._cond:
            if gen != self._gen:
                return
            if self._latest is not None:
                self._dropped += 1
            stamp = t
            inner = float(frame.t_capture_s)
            last = self._last_stamp_s
            if self._inner_stamps and inner <= t and (last is None or inner > last):
                stamp = inner  # the exposure instant, on our clock
            self._last_stamp_s = stamp
            self._latest = Frame(image=frame.image, t_capture_s=stamp, seq=self._seq)
            self._seq += 1
            self._frames += 1
            self._last_error = None
            self._arrivals.append(t)
            self._last_arrival_s = t
            self._size_wh = frame.size_wh
            self._cond.notify_all()
