"""service.sim.encode: every codec's file decodes with OpenCV; ffv1 is exact; x264 is
reproducible and follows its bit rate; a missing ffmpeg or encoder is a clear InputError."""

from __future__ import annotations

import hashlib
import os
import re
import stat
from pathlib import Path

import cv2
import numpy as np
import pytest

from service.errors import InputError
from service.sim.encode import CODECS, VideoWriter, ffmpeg_command, video_spec

SIZE_WH = (160, 96)
FPS = 30.0


def _frames(n: int, seed: int = 0) -> list[np.ndarray]:
    """(H, W, 3) uint8: a moving gradient plus noise, so the codecs have work to do."""
    rng = np.random.default_rng(seed)
    w, h = SIZE_WH
    u = np.arange(w)[None, :]
    v = np.arange(h)[:, None]
    out = []
    for i in range(n):
        base = 90.0 + 60.0 * np.sin((u + 3 * i) / 17.0) * np.cos(v / 11.0)
        grey = base + rng.normal(0.0, 6.0, (h, w))
        img = np.stack([grey, grey * 0.9 + 10, grey * 0.8 + 20], axis=2)
        out.append(np.clip(img, 0, 255).astype(np.uint8))
    return out


def _write(path: Path, codec: str, frames: list[np.ndarray], mbps: float | None = None) -> Path:
    spec = video_spec(codec, mbps)
    out = path / f"{codec}-{mbps}-{spec.file_name}"
    with VideoWriter(out, spec, FPS, SIZE_WH) as vw:
        for img in frames:
            vw.write(img)
    return out


def _decode(path: Path) -> list[np.ndarray]:
    cap = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG)
    images = []
    try:
        while True:
            ok, img = cap.read()
            if not ok:
                break
            images.append(img)
    finally:
        cap.release()
    return images


@pytest.mark.parametrize("codec", CODECS)
def test_each_codec_decodes_with_frame_count_and_size(tmp_path: Path, codec: str) -> None:
    frames = _frames(25)
    images = _decode(_write(tmp_path, codec, frames))
    assert len(images) == len(frames)
    assert all(img.shape == (SIZE_WH[1], SIZE_WH[0], 3) for img in images)
    # every codec keeps the picture: mean absolute error well under the 6-level noise + detail
    err = np.mean([np.abs(a.astype(float) - b).mean() for a, b in zip(images, frames, strict=True)])
    assert err < 12.0, err


def test_ffv1_is_lossless(tmp_path: Path) -> None:
    frames = _frames(10, seed=3)
    images = _decode(_write(tmp_path, "ffv1", frames))
    assert len(images) == len(frames)
    for a, b in zip(images, frames, strict=True):
        assert np.array_equal(a, b)


def test_h264_is_reproducible_and_follows_the_bit_rate(tmp_path: Path) -> None:
    frames = _frames(60, seed=5)
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    a = _write(tmp_path / "a", "h264", frames, 2.0)
    b = _write(tmp_path / "b", "h264", frames, 2.0)
    digest = [hashlib.md5(p.read_bytes()).hexdigest() for p in (a, b)]
    assert digest[0] == digest[1]  # one encoder thread: same frames, same bytes
    low = _write(tmp_path, "h264", frames, 0.2)
    assert low.stat().st_size < 0.5 * a.stat().st_size


def test_ffmpeg_command_has_one_thread_and_a_2s_gop() -> None:
    cmd = ffmpeg_command("ffmpeg", Path("v.mp4"), video_spec("h265", 8.0), 30.0, (1280, 720))
    joined = " ".join(cmd)
    assert "-c:v libx265" in joined and "-threads 1" in joined and "-g 60" in joined
    assert "-b:v 8M -maxrate 8M -bufsize 16M" in joined and "frame-threads=1" in joined
    assert "-s 1280x720" in joined and cmd[-1] == "v.mp4"


@pytest.mark.parametrize(
    ("codec", "mbps", "message"),
    [
        ("vp9", None, "unknown codec 'vp9'"),
        ("mp4v", 4.0, "--bitrate-mbps applies to h264 and h265 only, not to mp4v"),
        ("ffv1", 4.0, "not to ffv1"),
        ("h264", 0.0, "--bitrate-mbps must be within"),
    ],
    ids=["unknown", "mp4v-rate", "ffv1-rate", "zero-rate"],
)
def test_bad_spec(codec: str, mbps: float | None, message: str) -> None:
    with pytest.raises(InputError, match=re.escape(message)):
        video_spec(codec, mbps)


def test_defaults() -> None:
    assert video_spec().codec == "mp4v" and video_spec().file_name == "video.mp4"
    assert video_spec("h264").bitrate_mbps == 4.0
    assert video_spec("mjpeg").file_name == "video.avi"
    assert video_spec("ffv1").bitrate_mbps is None


def test_no_ffmpeg_on_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(InputError, match="needs the ffmpeg command-line tool"):
        VideoWriter(tmp_path / "v.mp4", video_spec("h264"), FPS, SIZE_WH)
    assert not (tmp_path / "v.mp4").exists()


def test_ffmpeg_without_the_encoder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    fake = tmp_path / "ffmpeg"
    fake.write_text("#!/bin/sh\necho \"Codec 'libx265' is not recognized by FFmpeg.\"\n")
    fake.chmod(fake.stat().st_mode | stat.S_IXUSR)
    monkeypatch.setenv("PATH", str(tmp_path) + os.pathsep + "/bin")
    with pytest.raises(InputError, match="needs ffmpeg's libx265 encoder"):
        VideoWriter(tmp_path / "v.mp4", video_spec("h265"), FPS, SIZE_WH)


def test_ffmpeg_failing_midway_is_an_input_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """An ffmpeg that accepts the encoder check but dies on the stream: the error says so."""
    fake = tmp_path / "ffmpeg"
    fake.write_text(
        '#!/bin/sh\ncase "$*" in *"-h encoder="*) echo "Encoder libx264 [fake]"; exit 0;; esac\n'
        'echo "Conversion failed!" >&2\nexit 1\n'
    )
    fake.chmod(fake.stat().st_mode | stat.S_IXUSR)
    monkeypatch.setenv("PATH", str(tmp_path) + os.pathsep + "/bin")
    with (  # the failure shows at a write or at the close
        pytest.raises(InputError, match=r"ffmpeg could not write .* Conversion failed!"),
        VideoWriter(tmp_path / "v.mp4", video_spec("h264"), FPS, SIZE_WH) as vw,
    ):
        for img in _frames(30):
            vw.write(img)
