"""ReadAheadSource: the same frames as the wrapped source, in order, with its end, its
errors and its corrupt-frame count; close() never hangs."""

import threading
from pathlib import Path

import cv2
import numpy as np
import pytest

from service.adapters.sources import ReadAheadSource, VideoFileSource
from service.errors import InputError
from service.frame import Frame
from service.tracking.integrity import frame_signature
from service.vision.background import to_gray

W, H, FPS, N = 96, 64, 25.0, 40


def _write(path: Path, fourcc: str) -> Path:
    rng = np.random.default_rng(5)
    w = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*fourcc), FPS, (W, H))
    assert w.isOpened()
    for _ in range(N):
        w.write(rng.integers(0, 255, (H, W, 3)).astype(np.uint8))
    w.release()
    return path


def _drain(src: VideoFileSource | ReadAheadSource) -> list[Frame]:
    out = []
    while (f := src.read()) is not None:
        out.append(f)
    return out


class _Fake:
    """A source of n tiny frames that raises `fail` instead of frame `fail_at` (if set)."""

    def __init__(self, n: int, fail_at: int | None = None) -> None:
        self.n, self.fail_at, self.i = n, fail_at, 0
        self.reader_threads: set[str] = set()

    size_wh = (4, 3)
    nominal_fps = 10.0
    corrupt_frames = 0
    expected_frames = 0

    def read(self) -> Frame | None:
        self.reader_threads.add(threading.current_thread().name)
        if self.fail_at is not None and self.i == self.fail_at:
            raise InputError(f"bad frame {self.i}")
        if self.i >= self.n:
            return None
        self.i += 1
        return Frame(np.full((3, 4), self.i, np.uint8), self.i / 10.0, self.i - 1)


@pytest.mark.parametrize("depth", [1, 4])
def test_same_frames_in_order_as_the_file_source(tmp_path: Path, depth: int) -> None:
    p = _write(tmp_path / "v.mp4", "mp4v")
    with VideoFileSource(p) as src:
        direct = _drain(src)
    with VideoFileSource(p) as src, ReadAheadSource(src, depth) as ahead:
        assert ahead.size_wh == (W, H)
        assert ahead.nominal_fps == pytest.approx(FPS)
        assert ahead.expected_frames == src.expected_frames
        frames = _drain(ahead)
        assert ahead.read() is None
        assert ahead.corrupt_frames == 0
    assert [f.seq for f in frames] == [f.seq for f in direct] == list(range(N))
    assert [f.t_capture_s for f in frames] == [f.t_capture_s for f in direct]
    assert all(np.array_equal(a.image, b.image) for a, b in zip(frames, direct, strict=True))


def test_truncated_tail_counts_are_final_after_the_end(tmp_path: Path) -> None:
    p = _write(tmp_path / "v.avi", "MJPG")
    data = p.read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[: len(data) * 6 // 10])
    with VideoFileSource(cut) as src:
        direct = len(_drain(src))
        direct_corrupt = src.corrupt_frames
    with VideoFileSource(cut) as src, ReadAheadSource(src) as ahead:
        frames = _drain(ahead)
        assert ahead.corrupt_frames == src.corrupt_frames == direct_corrupt
    assert 0 < len(frames) == direct < N
    assert len(frames) + direct_corrupt == N


def test_an_error_of_the_source_comes_after_the_frames_before_it() -> None:
    fake = _Fake(10, fail_at=6)
    with ReadAheadSource(fake, depth=2) as ahead:
        got = [ahead.read() for _ in range(6)]
        with pytest.raises(InputError, match="bad frame 6"):
            ahead.read()
        assert ahead.read() is None
    assert [f.seq for f in got if f is not None] == list(range(6))
    assert fake.reader_threads == {"read-ahead"}


def test_close_before_the_end_stops_the_thread() -> None:
    fake = _Fake(10**9)
    ahead = ReadAheadSource(fake, depth=2)
    first = ahead.read()
    assert first is not None and first.seq == 0
    ahead.close()
    assert not any(t.name == "read-ahead" and t.is_alive() for t in threading.enumerate())
    assert ahead.read() is None
    # The thread stopped at the full queue: it read at most depth + 2 frames.
    assert fake.i <= 1 + 2 + 1


def test_convert_runs_in_the_thread_and_gives_the_converted_frames(tmp_path: Path) -> None:
    p = _write(tmp_path / "v.mp4", "mp4v")
    with VideoFileSource(p) as src:
        direct = _drain(src)
    threads: set[str] = set()

    def grey(image: np.ndarray) -> np.ndarray:
        threads.add(threading.current_thread().name)
        return to_gray(image)

    with VideoFileSource(p) as src, ReadAheadSource(src, 2, convert=grey) as ahead:
        frames = _drain(ahead)
    assert threads == {"read-ahead"}
    assert [(f.seq, f.t_capture_s) for f in frames] == [(f.seq, f.t_capture_s) for f in direct]
    for a, b in zip(frames, direct, strict=True):
        assert a.image.shape == (H, W)
        # Bit for bit the chain's own conversion of the colour frame (and of any crop of it).
        assert np.array_equal(a.image, to_gray(b.image))
        assert np.array_equal(a.image[5:40, 7:61], to_gray(b.image[5:40, 7:61]))


def test_sign_gives_each_frame_the_guards_signature_of_its_converted_image(
    tmp_path: Path,
) -> None:
    p = _write(tmp_path / "v.mp4", "mp4v")
    with VideoFileSource(p) as src, ReadAheadSource(src, 2, convert=to_gray) as ahead:
        unsigned = _drain(ahead)
    with (
        VideoFileSource(p) as src,
        ReadAheadSource(src, 2, convert=to_gray, sign=frame_signature) as ahead,
    ):
        signed = _drain(ahead)
    assert all(f.signature is None for f in unsigned)
    for a, b in zip(signed, unsigned, strict=True):
        assert np.array_equal(a.image, b.image)
        assert a.signature == frame_signature(b.image)
