"""`runway-tracker simulate --codec`: each codec's video decodes with OpenCV (frame count, the
camera's size), scenario.json records codec and bit rate, bad input exits 2."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import pytest

from calibration.camera_file import load_camera
from service.cli import main
from service.sim.output import video_path

N_FRAMES = 3


def _simulate(out: Path, *extra: str) -> int:
    argv = ["simulate", "approach", "--out", str(out), "--seed", "7", "--frames", str(N_FRAMES),
            "--start-range-m", "1000", *extra]  # fmt: skip
    try:
        return main(argv)
    except SystemExit as exc:  # argparse usage errors
        return int(exc.code or 0)


@pytest.mark.parametrize(
    ("extra", "codec", "file_name", "want_mbps", "fourcc"),
    [
        ([], "mp4v", "video.mp4", None, b"FMP4"),  # the default: what OpenCV calls mp4v
        (["--codec", "mp4v"], "mp4v", "video.mp4", None, b"FMP4"),
        (["--codec", "mjpeg"], "mjpeg", "video.avi", None, b"MJPG"),
        (["--codec", "h264", "--bitrate-mbps", "8"], "h264", "video.mp4", 8.0, b"h264"),
        (["--codec", "h265"], "h265", "video.mp4", 4.0, b"hevc"),
        (["--codec", "ffv1"], "ffv1", "video.avi", None, b"ffv1"),
    ],
    ids=["default", "mp4v", "mjpeg", "h264-8M", "h265", "ffv1"],
)
def test_codec_writes_a_decodable_video(
    tmp_path: Path,
    extra: list[str],
    codec: str,
    file_name: str,
    want_mbps: float | None,
    fourcc: bytes,
) -> None:
    out = tmp_path / "run"
    assert _simulate(out, *extra) == 0
    meta = json.loads((out / "scenario.json").read_text(encoding="utf-8"))
    assert meta["video"] == {"file": file_name, "codec": codec, "bitrate_mbps": want_mbps}
    assert video_path(out) == out / file_name
    others = {"video.mp4", "video.avi"} - {file_name}
    assert not any((out / o).exists() for o in others)
    cam = load_camera(out / "camera.yaml")
    cap = cv2.VideoCapture(str(out / file_name), cv2.CAP_FFMPEG)
    shapes = []
    try:
        assert int(cap.get(cv2.CAP_PROP_FOURCC)).to_bytes(4, "little") == fourcc
        while True:
            ok, img = cap.read()
            if not ok:
                break
            shapes.append(img.shape)
    finally:
        cap.release()
    assert shapes == [(cam.image_size_wh[1], cam.image_size_wh[0], 3)] * N_FRAMES


def test_without_ffmpeg_exits_2(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    empty = tmp_path / "empty-bin"
    empty.mkdir()
    monkeypatch.setenv("PATH", str(empty))
    assert _simulate(tmp_path / "r", "--codec", "ffv1") == 2
    err = capsys.readouterr().err
    assert "--codec ffv1 needs the ffmpeg command-line tool" in err
    assert not (tmp_path / "r" / "video.avi").exists()


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--codec", "mp4v", "--bitrate-mbps", "4"], "applies to h264 and h265 only"),
        (["--codec", "h264", "--bitrate-mbps", "-1"], "--bitrate-mbps must be within"),
        (["--codec", "vp9"], "invalid choice: 'vp9'"),
    ],
    ids=["mp4v-rate", "negative-rate", "unknown-codec"],
)
def test_bad_codec_options_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], message: str
) -> None:
    assert _simulate(tmp_path / "r", *extra) == 2
    assert message in capsys.readouterr().err
