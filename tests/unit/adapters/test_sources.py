"""Frame sources on real files decoded by OpenCV: video, image folder, truncated tails."""

import csv
import functools
import http.server
import threading
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest

from service.adapters.sources import (
    ImageFolderSource,
    LiveCaptureSource,
    VideoFileSource,
    open_source,
)
from service.errors import InputError, SourceError
from service.frame import Frame

W, H, FPS, N = 160, 120, 25.0, 30


def _frames(n: int = N) -> list[np.ndarray]:
    rng = np.random.default_rng(3)
    return [rng.integers(0, 255, (H, W, 3)).astype(np.uint8) for _ in range(n)]


def _write(path: Path, fourcc: str, n: int = N) -> Path:
    w = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*fourcc), FPS, (W, H))
    assert w.isOpened()
    for f in _frames(n):
        w.write(f)
    w.release()
    return path


def _read_all(src: VideoFileSource | ImageFolderSource) -> list[Frame]:
    out = []
    while (f := src.read()) is not None:
        out.append(f)
    return out


@pytest.mark.parametrize(("name", "fourcc"), [("v.mp4", "mp4v"), ("v.avi", "MJPG")])
def test_video_file_frames_and_container_timestamps(tmp_path: Path, name: str, fourcc: str) -> None:
    p = _write(tmp_path / name, fourcc)
    with VideoFileSource(p) as src:
        assert src.size_wh == (W, H)
        assert src.nominal_fps == pytest.approx(FPS)
        frames = _read_all(src)
        assert src.corrupt_frames == 0
    assert [f.seq for f in frames] == list(range(N))
    np.testing.assert_allclose([f.t_capture_s for f in frames], np.arange(N) / FPS, atol=1e-3)
    assert frames[0].image.shape == (H, W, 3)


def test_truncated_avi_tail_is_counted_and_skipped(tmp_path: Path) -> None:
    p = _write(tmp_path / "v.avi", "MJPG")
    data = p.read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[: len(data) * 6 // 10])
    with VideoFileSource(cut) as src:
        frames = _read_all(src)
        assert 0 < len(frames) < N
        assert len(frames) + src.corrupt_frames == N
        assert src.read() is None


def test_zeroed_mp4_tail_is_counted_and_skipped(tmp_path: Path) -> None:
    p = _write(tmp_path / "v.mp4", "mp4v")
    data = bytearray(p.read_bytes())
    moov = data.find(b"moov")
    start = int(moov * 0.6)
    data[start : moov - 8] = bytes(moov - 8 - start)
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(bytes(data))
    with VideoFileSource(bad) as src:
        frames = _read_all(src)
        assert 0 < len(frames) < N
        assert src.corrupt_frames == N - len(frames)
        assert src.missing_frames > 0


def test_missing_and_unreadable_video(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="not found"):
        VideoFileSource(tmp_path / "nope.mp4")
    junk = tmp_path / "junk.mp4"
    junk.write_bytes(b"this is not a video" * 100)
    with pytest.raises(InputError, match=r"cannot be opened|no decodable"):
        VideoFileSource(junk)


def _folder(tmp_path: Path, n: int = 5) -> Path:
    d = tmp_path / "imgs"
    d.mkdir()
    for i, f in enumerate(_frames(n)):
        cv2.imwrite(str(d / f"f{i:03d}.png"), f)
    return d


def test_image_folder_with_fps(tmp_path: Path) -> None:
    d = _folder(tmp_path)
    with ImageFolderSource(d, fps=10.0) as src:
        frames = _read_all(src)
    assert [f.t_capture_s for f in frames] == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4])
    assert frames[2].image.shape == (H, W, 3)


def test_image_folder_with_sidecar_and_a_corrupt_image(tmp_path: Path) -> None:
    d = _folder(tmp_path)
    (d / "f002.png").write_bytes(b"broken")
    with (d / "timestamps.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["filename", "time_s"])
        for i in range(5):
            w.writerow([f"f{i:03d}.png", 100.0 + 0.5 * i])
    with ImageFolderSource(d) as src:
        frames = _read_all(src)
        assert src.corrupt_frames == 1
    assert [f.t_capture_s for f in frames] == pytest.approx([100.0, 100.5, 101.5, 102.0])
    assert [f.seq for f in frames] == [0, 1, 2, 3]


@pytest.mark.parametrize(
    ("setup", "match"),
    [("missing", "not found"), ("empty", "no images"), ("no-time", "sidecar")],
)
def test_image_folder_bad_inputs(tmp_path: Path, setup: str, match: str) -> None:
    d = tmp_path / "d"
    if setup != "missing":
        d.mkdir()
    if setup == "no-time":
        cv2.imwrite(str(d / "a.png"), _frames(1)[0])
    with pytest.raises(InputError, match=match):
        ImageFolderSource(d)


def test_v4l2_device_that_does_not_exist() -> None:
    with pytest.raises(SourceError, match="cannot be opened"):
        LiveCaptureSource(97)


@pytest.fixture
def http_dir(tmp_path: Path) -> Iterator[tuple[str, Path]]:
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(tmp_path))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}", tmp_path
    finally:
        server.shutdown()
        server.server_close()


def test_http_stream_uses_clock_timestamps(http_dir: tuple[str, Path]) -> None:
    base, d = http_dir
    # A plain HTTP server cannot serve byte ranges, so the stream must be readable in order.
    _write(d / "v.avi", "MJPG")
    ticks = iter(np.arange(1000) * 0.5)
    src = open_source(f"{base}/v.avi")
    assert isinstance(src, LiveCaptureSource)
    with LiveCaptureSource(f"{base}/v.avi", clock=lambda: float(next(ticks))) as live:
        frames = [live.read() for _ in range(5)]
    src.close()
    assert [f.seq for f in frames if f] == [0, 1, 2, 3, 4]
    assert [f.t_capture_s for f in frames if f] == [0.0, 0.5, 1.0, 1.5, 2.0]


def test_http_stream_that_is_not_there(http_dir: tuple[str, Path]) -> None:
    base, _ = http_dir
    with pytest.raises(SourceError):
        LiveCaptureSource(f"{base}/missing.mp4")


def test_open_source_dispatch(tmp_path: Path) -> None:
    d = _folder(tmp_path)
    with pytest.raises(InputError):  # folder without fps or sidecar
        open_source(str(d))
    assert isinstance(open_source(str(d), fps=5.0), ImageFolderSource)
    v = _write(tmp_path / "v.mp4", "mp4v")
    assert isinstance(open_source(str(v)), VideoFileSource)
