"""LiveSource around real video files (OpenCV decode): deadlines, reconnects, stamps, health.

Failure modes a camera shows (refusing to open, dying mid-stream, a read that never returns)
are produced by wrapping the real file source, so the wrapper is tested on real frames.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from types import TracebackType
from typing import Self

import cv2
import numpy as np
import pytest

from service.adapters.live import LiveSource
from service.adapters.source import FrameSource
from service.adapters.sources import VideoFileSource
from service.errors import SourceError
from service.frame import Frame
from service.sim.live import SimulatedCamera
from service.sim.scenario import make_scenario

N_FRAMES = 20


@pytest.fixture(scope="module")
def clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("clip") / "clip.avi"
    w = cv2.VideoWriter(str(p), cv2.VideoWriter.fourcc(*"MJPG"), 30.0, (160, 120))
    rng = np.random.default_rng(5)
    for i in range(N_FRAMES):
        img = rng.integers(0, 255, (120, 160, 3), dtype=np.uint8)
        cv2.putText(img, str(i), (10, 60), cv2.FONT_HERSHEY_SIMPLEX, 1.0, (255, 255, 255), 2)
        w.write(img)
    w.release()
    return p


class Wrapped:
    """The real file source, with a failure injected after `fail_after` frames."""

    def __init__(
        self,
        inner: FrameSource,
        fail_after: int | None,
        mode: str,
        release: threading.Event | None = None,
    ) -> None:
        self.inner = inner
        self.fail_after = fail_after
        self.mode = mode
        self.release = release
        self.n = 0

    @property
    def size_wh(self) -> tuple[int, int]:
        return self.inner.size_wh

    @property
    def nominal_fps(self) -> float:
        return self.inner.nominal_fps

    @property
    def corrupt_frames(self) -> int:
        return self.inner.corrupt_frames

    def read(self) -> Frame | None:
        if self.fail_after is not None and self.n >= self.fail_after:
            if self.mode == "raise":
                raise SourceError("camera went away")
            assert self.release is not None
            self.release.wait(30)  # a read that blocks (a dead TCP stream)
            raise SourceError("blocked read finally failed")
        self.n += 1
        return self.inner.read()

    def __enter__(self) -> Self:
        self.inner.__enter__()
        return self

    def __exit__(
        self, et: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.inner.__exit__(et, e, tb)


def _read_n(src: LiveSource, n: int, timeout_s: float = 20.0) -> list[Frame]:
    out: list[Frame] = []
    end = time.monotonic() + timeout_s
    while len(out) < n and time.monotonic() < end:
        try:
            f = src.read()
        except SourceError:
            continue
        if f is None:
            break
        out.append(f)
    return out


def test_frames_are_restamped_monotonic_with_increasing_seq(clip: Path) -> None:
    with LiveSource(lambda: VideoFileSource(clip), pace_fps=60.0) as src:
        frames = _read_n(src, N_FRAMES)
        assert src.read() is None  # a finite file without loop ends
    assert len(frames) >= N_FRAMES // 2  # newest-only: a slow reader may skip some
    seqs = [f.seq for f in frames]
    ts = [f.t_capture_s for f in frames]
    assert seqs == sorted(set(seqs)) and ts == sorted(ts)
    assert all(abs(t - time.monotonic()) < 60 for t in ts)  # the monotonic clock, not the file's
    h = src.health()
    assert h.frames == frames[-1].seq + 1 and h.ended


def test_loop_reopens_a_finite_source(clip: Path) -> None:
    with LiveSource(lambda: VideoFileSource(clip), pace_fps=200.0, loop=True) as src:
        frames = _read_n(src, 3 * N_FRAMES)
        h = src.health()
    assert len(frames) == 3 * N_FRAMES
    assert h.opens >= 3 and not h.ended
    assert [f.seq for f in frames] == sorted(f.seq for f in frames)


def test_a_dying_source_is_reopened_with_seq_and_time_continuing(clip: Path) -> None:
    opens = {"n": 0}

    def opener() -> FrameSource:
        opens["n"] += 1
        return Wrapped(VideoFileSource(clip), 5, "raise")

    with LiveSource(opener, pace_fps=100.0, retry_initial_s=0.02, retry_max_s=0.05) as src:
        frames = _read_n(src, 18)
        h = src.health()
    assert len(frames) == 18
    assert opens["n"] >= 4 and h.disconnects >= 3
    ts = [f.t_capture_s for f in frames]
    assert ts == sorted(ts) and [f.seq for f in frames] == sorted({f.seq for f in frames})


def test_failing_opens_are_retried_and_counted(clip: Path) -> None:
    attempts: list[float] = []

    def opener() -> FrameSource:
        attempts.append(time.monotonic())
        if len(attempts) <= 4:
            raise SourceError("connection refused")
        return VideoFileSource(clip)

    with LiveSource(opener, retry_initial_s=0.02, retry_max_s=0.08, pace_fps=100.0) as src:
        frames = _read_n(src, 5)
        h = src.health()
    assert len(frames) == 5
    assert h.open_failures == 4 and h.opens == 1
    gaps = np.diff(attempts[:5])
    print(f"reopen waits (s): {np.round(gaps, 3).tolist()} (backoff 0.02 doubling, cap 0.08)")
    assert gaps[-1] >= gaps[0]  # the wait grows (doubling, capped)


def test_read_never_blocks_past_its_deadline_and_a_stuck_read_is_abandoned(clip: Path) -> None:
    release = threading.Event()
    made = {"n": 0}

    def opener() -> FrameSource:
        made["n"] += 1
        # the first connection hangs forever after 3 frames; later ones are healthy
        return Wrapped(VideoFileSource(clip), 3 if made["n"] == 1 else None, "hang", release)

    src = LiveSource(opener, read_deadline_s=0.1, hang_s=0.3, pace_fps=50.0, stale_after_s=0.2)
    with src:
        longest = 0.0
        got: list[Frame] = []
        misses = 0
        end = time.monotonic() + 20
        while len(got) < 8 and time.monotonic() < end:
            t0 = time.monotonic()
            try:
                f = src.read()
                if f is not None:
                    got.append(f)
            except SourceError:
                misses += 1
                if misses == 2:
                    assert not src.health().healthy  # stale: no frames arriving
            longest = max(longest, time.monotonic() - t0)
        h = src.health()
        release.set()
    print(f"longest read {longest * 1e3:.0f} ms with a 100 ms deadline; {misses} deadline misses")
    assert len(got) == 8 and misses >= 1
    assert h.abandoned_reads == 1 and made["n"] == 2 and h.healthy
    assert longest < 0.5


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(SourceError, match="retry_initial_s"):
        LiveSource(lambda: VideoFileSource("x"), retry_initial_s=1.0, retry_max_s=0.5)
    with pytest.raises(SourceError):
        LiveSource(lambda: VideoFileSource("x"), read_deadline_s=0.0)


def test_health_before_any_frame_and_unopenable_source(tmp_path: Path) -> None:
    with LiveSource(
        lambda: VideoFileSource(tmp_path / "missing.mp4"),
        read_deadline_s=0.05,
        retry_initial_s=0.01,
        retry_max_s=0.02,
    ) as src:
        with pytest.raises(SourceError, match="no frame within"):
            src.read()
        time.sleep(0.1)
        h = src.health()
    assert not h.healthy and h.frames == 0 and h.last_frame_age_s is None
    assert h.open_failures >= 1 and h.last_error is not None and "not found" in h.last_error


def test_credentials_in_camera_urls_never_reach_health_or_logs() -> None:
    def opener() -> FrameSource:
        raise SourceError("camera rtsp://admin:s3cret@10.0.0.20/stream cannot be opened")

    with LiveSource(
        opener,
        name="rtsp://admin:s3cret@10.0.0.20/stream",
        read_deadline_s=0.05,
        retry_initial_s=0.01,
        retry_max_s=0.02,
    ) as src:
        with pytest.raises(SourceError) as err:
            src.read()
        time.sleep(0.05)
        h = src.health()
    assert "s3cret" not in str(err.value) and "s3cret" not in repr(h)
    assert h.name == "rtsp://***@10.0.0.20/stream"


@pytest.mark.parametrize("inner_stamps", [True, False])
def test_simulated_camera_keeps_its_exposure_stamps(inner_stamps: bool) -> None:
    # The simulated camera stamps each frame with its scheduled exposure on the monotonic
    # clock (t0 + k / fps); behind LiveSource that stamp is kept with inner_stamps (else the
    # arrival, after rendering, would be taken as the capture time).
    fps = 30.0
    sc = make_scenario("approach", seed=1, start_range_m=400.0, fps=fps)
    with LiveSource(lambda: SimulatedCamera(sc), inner_stamps=inner_stamps) as src:
        frames = _read_n(src, 12)
        now = time.monotonic()
    assert len(frames) == 12
    t = np.array([f.t_capture_s for f in frames])
    assert np.all(np.diff(t) > 0) and t[-1] <= now
    k = np.diff(t) * fps  # whole frame periods for exposure stamps
    on_grid = np.abs(k - np.round(k)) < 1e-6
    if inner_stamps:
        assert np.all(on_grid)
    else:
        assert not np.all(on_grid)
