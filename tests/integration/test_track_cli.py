"""`runway-tracker track` end to end on generated mp4v videos, and every bad input."""

import csv
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from calibration.camera_file import CameraIntrinsics, save_opencv_camera
from tests.unit.vision.synthetic import sky_with_aircraft

CAM = CameraIntrinsics.from_fov(640, 360, 10.0)
B = 8.5
FPS = 30.0
N = 45
REQUIRED = ["frame", "time_s", "valid", "range_m", "x_m", "y_m", "z_m"]
EXTRA = ["span_px", "meas_range_m", "sigma_range_m", "status"]


def _truth(i: int) -> np.ndarray:
    """Straight-in approach: 330 m -> ~290 m at 30 m/s, slightly right and above."""
    z = 330.0 - 30.0 * i / FPS
    return np.array([6.0 + 0.02 * i, -9.0 + 0.01 * i, z])


def _video(path: Path, n: int = N) -> Path:
    rng = np.random.default_rng(11)
    w = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"mp4v"), FPS, CAM.image_size_wh)
    assert w.isOpened()
    for i in range(n):
        g = sky_with_aircraft(CAM, _truth(i), B, rng=rng, noise_sigma=1.0)
        w.write(cv2.cvtColor(g, cv2.COLOR_GRAY2BGR))
    w.release()
    return path


@pytest.fixture(scope="module")
def clip(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("clip")
    cam = d / "camera.yaml"
    save_opencv_camera(cam, CAM)
    return _video(d / "approach.mp4"), cam


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "service", "track", *args], capture_output=True, text=True
    )


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def test_tracks_a_generated_approach(clip: tuple[Path, Path], tmp_path: Path) -> None:
    video, cam = clip
    out = tmp_path / "track.csv"
    res = _run(str(video), "--camera", str(cam), "--wingspan", "8.5", "--out", str(out))
    assert res.returncode == 0, res.stderr
    assert "frames decoded" in res.stdout and "tracked (valid)" in res.stdout
    rows = _rows(out)
    assert len(rows) == N
    assert set(REQUIRED + EXTRA) <= set(rows[0])
    assert [int(r["frame"]) for r in rows] == list(range(N))
    np.testing.assert_allclose([float(r["time_s"]) for r in rows], np.arange(N) / FPS, atol=1e-3)
    valid = [r for r in rows if r["valid"] == "1"]
    assert len(valid) >= N // 2
    assert rows[0]["valid"] == "0"  # not before a few consistent fixes
    for r in rows:
        if r["valid"] == "0":
            assert r["x_m"] == r["y_m"] == r["z_m"] == r["range_m"] == ""
    for r in valid:
        truth = _truth(int(r["frame"]))
        pos = np.array([float(r["x_m"]), float(r["y_m"]), float(r["z_m"])])
        assert np.linalg.norm(pos - truth) < 0.01 * np.linalg.norm(truth)
        assert float(r["range_m"]) == pytest.approx(np.linalg.norm(pos), rel=1e-4)


def test_truncated_tail_is_counted_and_processing_goes_on(
    clip: tuple[Path, Path], tmp_path: Path
) -> None:
    video, cam = clip
    data = bytearray(video.read_bytes())
    moov = data.find(b"moov")
    start = int(moov * 0.7)
    data[start : moov - 8] = bytes(moov - 8 - start)
    bad = tmp_path / "truncated.mp4"
    bad.write_bytes(bytes(data))
    out = tmp_path / "track.csv"
    res = _run(str(bad), "--camera", str(cam), "--wingspan", "8.5", "--out", str(out))
    assert res.returncode == 0, res.stderr
    rows = _rows(out)
    assert 0 < len(rows) < N
    line = next(ln for ln in res.stdout.splitlines() if ln.startswith("corrupt / skipped"))
    assert int(line.split()[-1]) == N - len(rows)


@pytest.mark.parametrize(
    ("case", "match"),
    [
        ("missing-video", "video file not found"),
        ("unreadable-video", "video"),
        ("malformed-camera", "camera file"),
        ("missing-camera", "camera file not found"),
        ("wingspan-text", "--wingspan must be a positive number"),
        ("wingspan-negative", "--wingspan must be a positive number"),
        ("wingspan-zero", "--wingspan must be a positive number"),
        ("wingspan-nan", "--wingspan must be a positive number"),
        ("size-mismatch", "is for 1280x720 images but the video is 640x360"),
        ("unwritable-out", "cannot write output file"),
    ],
)
def test_bad_input_exits_2_with_one_line(
    clip: tuple[Path, Path], tmp_path: Path, case: str, match: str
) -> None:
    video, cam = clip
    args = {
        "video": str(video),
        "camera": str(cam),
        "wingspan": "8.5",
        "out": str(tmp_path / "t.csv"),
    }
    if case == "missing-video":
        args["video"] = str(tmp_path / "none.mp4")
    elif case == "unreadable-video":
        junk = tmp_path / "junk.mp4"
        junk.write_bytes(b"\x00garbage" * 500)
        args["video"] = str(junk)
    elif case == "malformed-camera":
        bad = tmp_path / "cam.yaml"
        bad.write_text("%YAML:1.0\ncamera_matrix: [1, 2\n")
        args["camera"] = str(bad)
    elif case == "missing-camera":
        args["camera"] = str(tmp_path / "nocam.yaml")
    elif case.startswith("wingspan"):
        args["wingspan"] = {
            "wingspan-text": "wide",
            "wingspan-negative": "-3",
            "wingspan-zero": "0",
            "wingspan-nan": "nan",
        }[case]
    elif case == "size-mismatch":
        other = tmp_path / "cam720.yaml"
        save_opencv_camera(other, CameraIntrinsics.from_fov(1280, 720, 20.0))
        args["camera"] = str(other)
    elif case == "unwritable-out":
        args["out"] = str(tmp_path / "no" / "such" / "dir" / "t.csv")
    res = _run(
        args["video"],
        "--camera",
        args["camera"],
        "--wingspan",
        args["wingspan"],
        "--out",
        args["out"],
    )
    assert res.returncode == 2
    lines = [ln for ln in res.stderr.strip().splitlines() if ln.startswith("runway-tracker")]
    assert len(lines) == 1
    assert match in lines[0]


def test_decimated_search_still_tracks(clip: tuple[Path, Path], tmp_path: Path) -> None:
    # --search-every 3: without a track only every third frame is searched; the approach
    # is still acquired at once and tracked (the rows are the same contract).
    video, cam = clip
    out = tmp_path / "track.csv"
    args = (str(video), "--camera", str(cam), "--wingspan", "8.5", "--out", str(out))
    res = _run(*args, "--search-every", "3")
    assert res.returncode == 0, res.stderr
    rows = _rows(out)
    assert len(rows) == N
    assert rows[0]["span_px"] != ""  # frame 0 is searched
    assert sum(r["valid"] == "1" for r in rows) >= N // 2
    bad = _run(*args, "--search-every", "0")
    assert bad.returncode == 2 and "--search-every" in bad.stderr


def test_aircraft_model_options(clip: tuple[Path, Path], tmp_path: Path) -> None:
    # --fin-arm-m / --tip-chord-m turn on the heading model that knows the aircraft (fin
    # yaw, tip chord in the span); the run still tracks, and a value out of range is a
    # one-line error naming the option.
    video, cam = clip
    out = tmp_path / "track.csv"
    args = (str(video), "--camera", str(cam), "--wingspan", "8.5", "--out", str(out))
    res = _run(*args, "--fin-arm-m", "3.83", "--tip-chord-m", "0.9")
    assert res.returncode == 0, res.stderr
    rows = _rows(out)
    assert len(rows) == N
    assert sum(r["valid"] == "1" for r in rows) >= N // 2
    for opt, value, needle in (
        ("--fin-arm-m", "-1", "--fin-arm-m must be a positive number"),
        ("--fin-arm-m", "long", "--fin-arm-m must be a positive number"),
        ("--tip-chord-m", "9", "--tip-chord-m must be a number of metres from 0 up to"),
        ("--tip-chord-m", "nan", "--tip-chord-m must be a number of metres from 0 up to"),
        ("--speed-range-mps", "45,20", "--speed-range-mps must be MIN,MAX"),
        ("--speed-range-mps", "20", "--speed-range-mps must be MIN,MAX"),
        ("--speed-range-mps", "a,b", "--speed-range-mps must be MIN,MAX"),
        ("--speed-range-mps", "10,1000", "--speed-range-mps must be MIN,MAX"),
        ("--unmeasured-crab-deg", "-5", "--unmeasured-crab-deg must be a number of degrees"),
        ("--unmeasured-crab-deg", "60", "--unmeasured-crab-deg must be a number of degrees"),
        ("--unmeasured-crab-deg", "wide", "--unmeasured-crab-deg must be a number of degrees"),
    ):
        bad = _run(*args, opt, value)
        assert bad.returncode == 2, (opt, value)
        lines = [ln for ln in bad.stderr.strip().splitlines() if ln.startswith("runway-tracker")]
        assert len(lines) == 1 and needle in lines[0], bad.stderr


def test_speed_range_option(clip: tuple[Path, Path], tmp_path: Path) -> None:
    # The clip's aircraft flies at ~30 m/s: within 20,45 it is tracked as without the
    # option; with 50,100 no row is valid (its speed is confidently below 50).
    video, cam = clip
    base = (str(video), "--camera", str(cam), "--wingspan", "8.5")
    plain, within, outside = tmp_path / "a.csv", tmp_path / "b.csv", tmp_path / "c.csv"
    assert _run(*base, "--out", str(plain)).returncode == 0
    assert _run(*base, "--out", str(within), "--speed-range-mps", "20,45").returncode == 0
    assert _run(*base, "--out", str(outside), "--speed-range-mps", "50,100").returncode == 0
    n_valid = [sum(r["valid"] == "1" for r in _rows(p)) for p in (plain, within, outside)]
    assert n_valid[0] >= N // 2 and n_valid[1] == n_valid[0] and n_valid[2] == 0, n_valid
