"""`runway-tracker mark-range` as a user runs it: real image and camera files; the main cases in
a real process, the bad-input table through the same entry point in-process (each process
start costs ~2 s on the shared machine)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from calibration.camera_file import CameraIntrinsics, save_opencv_camera
from service.cli import main
from service.mark.attitude import Attitude
from service.mark.render import MarkScene, render_mark

DEG = math.pi / 180.0
CAM = CameraIntrinsics.from_fov(640, 480, 50.0, np.array([-0.12, 0.03, 0.0, 0.0, 0.0]))
ATT = Attitude(2.0 * DEG, -4.0 * DEG, 3.0 * DEG, 27.0 * DEG)
SCENE = MarkScene(120.0 / math.tan(25.0 * DEG), 5.0 * DEG, 120.0)


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "service", "mark-range", *args],
        capture_output=True,
        text=True,
        timeout=60,
    )


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("mark")
    paths = {
        "image": d / "mark.png",
        "camera": d / "camera.yaml",
        "blank": d / "blank.png",
        "small_camera": d / "camera_320.yaml",
        "not_image": d / "not_image.png",
    }
    cv2.imwrite(str(paths["image"]), render_mark(CAM, SCENE, ATT, noise_sigma=2.0, seed=5))
    cv2.imwrite(str(paths["blank"]), np.full((480, 640), 50, np.uint8))
    save_opencv_camera(paths["camera"], CAM)
    save_opencv_camera(paths["small_camera"], CameraIntrinsics.from_fov(320, 240, 50.0))
    paths["not_image"].write_text("this is not a PNG", encoding="utf-8")
    return paths


def test_paper_example_5_json() -> None:
    out = _cli(
        *("--x", "1", "--y", "0.5", "--altitude", "300", "--pitch", "10", "--roll", "5"),
        *("--yaw", "5", "--approach-angle", "20", "--diameter", "10", "--json"),
    )
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert set(data) == {"theta_deg", "gr_m", "sr_m", "gr_prime_m", "d1_m", "d2_m"}
    assert data["theta_deg"] == pytest.approx(26.22, rel=5e-4)
    assert data["gr_m"] == pytest.approx(609.26, rel=5e-4)
    assert data["sr_m"] == pytest.approx(679.01, rel=5e-4)
    assert data["d1_m"] == pytest.approx(206.67, rel=5e-4)


def test_paper_example_1_text() -> None:
    out = _cli("--x", "1", "--y", "0.5", "--altitude", "300")
    assert out.returncode == 0, out.stderr
    assert "26.57 deg" in out.stdout
    assert "600.00 m" in out.stdout
    for label in ("theta", "GR ", "SR ", "GR'", "d1", "d2"):
        assert label in out.stdout


def test_image_exact_json(files: dict[str, Path]) -> None:
    out = _cli(
        *("--image", str(files["image"]), "--camera", str(files["camera"])),
        *("--altitude", "120", "--pitch", "2", "--roll", "-4", "--yaw", "3"),
        *("--camera-tilt", "27", "--exact", "--json"),
    )
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["measurement"]["quality"] > 0.8
    assert data["measurement"]["x_px"] > data["measurement"]["y_px"] > 0
    ex = data["exact"]
    assert ex["gr_m"] == pytest.approx(SCENE.gr_m, rel=0.01)
    assert ex["sr_m"] == pytest.approx(SCENE.sr_m, rel=0.01)
    assert ex["theta_deg"] == pytest.approx(25.0, abs=0.1)
    assert ex["approach_angle_deg"] == pytest.approx(5.0, abs=0.1)
    assert ex["bearing_deg"] == pytest.approx(2.0, abs=0.1)
    assert ex["altitude_from_diameter_m"] == pytest.approx(120.0, rel=0.02)
    # the paper's answer on the same image is there too, and differs at 25 deg
    assert data["gr_m"] > 0 and abs(data["gr_m"] - SCENE.gr_m) / SCENE.gr_m > 0.01


def test_image_text_and_landing_target(files: dict[str, Path]) -> None:
    out = _cli(
        *("--image", str(files["image"]), "--camera", str(files["camera"])),
        *("--altitude", "120", "--pitch", "2", "--roll", "-4", "--yaw", "3"),
        *("--camera-tilt", "27", "--exact", "--landing-target"),
    )
    assert out.returncode == 0, out.stderr
    assert "exact camera-model solution" in out.stdout
    hex_line = [ln for ln in out.stdout.splitlines() if ln.startswith("LANDING_TARGET ")]
    assert len(hex_line) == 1
    raw = bytes.fromhex(hex_line[0].split()[1])
    assert raw[0] == 0xFD  # MAVLink 2 start byte


BAD = [
    ("altitude0", ["--x", "1", "--y", "0.5", "--altitude", "0"], "altitude must be > 0"),
    ("x0", ["--x", "0", "--y", "0.5", "--altitude", "300"], "x (ellipse extent across"),
    ("y-neg", ["--x", "1", "--y", "-2", "--altitude", "300"], "y (ellipse extent along"),
    ("roll90", ["--x", "1", "--y", "0.5", "--altitude", "300", "--roll", "90"], "roll must"),
    (
        "psi-100",
        ["--x", "1", "--y", "0.5", "--altitude", "300", "--approach-angle", "-100"],
        "approach angle must",
    ),
    ("x-nan", ["--x", "nan", "--y", "0.5", "--altitude", "300"], "finite"),
    ("x-only", ["--x", "1", "--altitude", "300"], "give --x and --y"),
    ("exact-no-image", ["--x", "1", "--y", "1", "--altitude", "3", "--exact"], "need --image"),
    ("not-a-number", ["--x", "one", "--y", "0.5", "--altitude", "300"], "invalid float"),
]


@pytest.mark.parametrize(("args", "message"), [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_paper_input_exits_2(
    args: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    code = _main_exit_code(["mark-range", *args])
    captured = capsys.readouterr()
    assert code == 2
    assert message in captured.err
    assert captured.out == ""


def _main_exit_code(argv: list[str]) -> int:
    """service.cli.main, with argparse's own usage errors (SystemExit 2) as a return code."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def test_bad_input_in_a_real_process() -> None:
    out = _cli("--x", "1", "--y", "0.5", "--altitude", "-3")
    assert out.returncode == 2
    assert "altitude must be > 0" in out.stderr
    assert out.stdout == ""


@pytest.mark.parametrize(
    ("image", "camera", "extra", "message"),
    [
        ("blank", "camera", [], "no mark found"),
        ("image", "small_camera", [], "camera file is for 320x240 images but the image is 640x480"),
        ("not_image", "camera", [], "cannot decode"),
        ("missing", "camera", [], "image file not found"),
        ("image", "missing", [], "camera file not found"),
        ("image", "camera", ["--yaw", "100"], "yaw must be strictly between"),
        ("image", "camera", ["--altitude", "-1"], "altitude must be > 0"),
        ("image", "camera", ["--camera-tilt", "95"], "camera tilt must be between -90 and 90"),
    ],
    ids=[
        "no-mark",
        "camera-size",
        "not-image",
        "no-image-file",
        "no-camera-file",
        "yaw",
        "h",
        "tilt95",
    ],
)
def test_bad_image_input_exits_2(
    files: dict[str, Path],
    image: str,
    camera: str,
    extra: list[str],
    message: str,
    capsys: pytest.CaptureFixture[str],
) -> None:
    img = files.get(image, files["image"].with_name("missing.png"))
    cam = files.get(camera, files["image"].with_name("missing.yaml"))
    args = ["--image", str(img), "--camera", str(cam), "--altitude", "120", "--camera-tilt", "27"]
    code = _main_exit_code(["mark-range", *args, *extra])
    captured = capsys.readouterr()
    assert code == 2, captured.out
    assert message in captured.err


def test_image_without_camera_exits_2(files: dict[str, Path]) -> None:
    out = _cli("--image", str(files["image"]), "--altitude", "120")
    assert out.returncode == 2
    assert "--image and --camera go together" in out.stderr
