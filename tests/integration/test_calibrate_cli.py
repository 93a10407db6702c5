"""`runway-tracker calibrate ...` end to end on real files: rendered board images written as
PNG and decoded by OpenCV, a real video file for --source, camera files read back by plain
cv2.FileStorage and by the tracker's loader, a survey CSV and the station file."""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pymap3d
import pytest
from PIL import Image  # matplotlib's dependency; reads the PNG's physical resolution

from calibration.board import parse_board_spec
from calibration.camera_file import load_camera, save_opencv_camera
from calibration.detect import BoardDetector
from calibration.station import geodetic_to_enu, load_station
from service.cli import main
from tests.unit.calibration import synth
from tests.unit.calibration.scene import make_scene, rotation_error_deg

CHECKER = "checkerboard:9x6:30"
CHARUCO = "charuco:7x5:30:22:DICT_5X5_100"
REPO = Path(__file__).resolve().parents[2]


def _render(
    spec_text: str, seed: int, fill: float, spread: float, whole: bool, count: int = 99
) -> list[np.ndarray]:
    cam = synth.true_camera()
    spec = parse_board_spec(spec_text)
    renderer = synth.Renderer(cam, spec)
    rng = np.random.default_rng(seed)
    poses = synth.view_poses(cam, spec, fill, spread, whole)[:count]
    return [renderer.render(p, rng) for p in poses]


@pytest.fixture(scope="module")
def checker_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("checker")
    for i, img in enumerate(_render(CHECKER, 5, 0.6, 1.3, True)):
        assert cv2.imwrite(str(d / f"view{i:02d}.png"), img)
    return d


@pytest.fixture(scope="module")
def calibrated(checker_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cal") / "camera.yaml"
    code = main(
        [
            "calibrate",
            "intrinsics",
            "--images",
            str(checker_dir),
            "--board",
            CHECKER,
            "--out",
            str(out),
            "--ros",
            str(out.with_name("camera_info.yaml")),
        ]
    )
    assert code == 0
    return out


def test_intrinsics_from_folder_writes_loadable_files(
    calibrated: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    true = synth.true_camera()
    fs = cv2.FileStorage(str(calibrated), cv2.FILE_STORAGE_READ)
    k = fs.getNode("camera_matrix").mat()
    d = fs.getNode("distortion_coefficients").mat()
    assert int(fs.getNode("image_width").real()) == 640
    assert fs.getNode("calibration_board").string() == CHECKER
    hfov_note = fs.getNode("hfov_deg").real()
    fs.release()
    assert k[0, 0] == pytest.approx(true.k[0, 0], rel=0.002)
    assert abs(k[0, 2] - true.k[0, 2]) < 1.0
    cam = load_camera(calibrated)
    assert np.allclose(cam.camera_matrix, k) and np.allclose(cam.dist_coeffs, d.reshape(-1))
    assert cam.hfov_deg == pytest.approx(hfov_note, abs=1e-9)
    ros = load_camera(calibrated.with_name("camera_info.yaml"))
    assert np.allclose(ros.camera_matrix, k) and np.allclose(ros.dist_coeffs, d.reshape(-1))
    picture = cv2.imread(str(calibrated.with_name("camera_coverage.png")))
    assert picture is not None and picture.shape[1] >= 960


def test_intrinsics_report(
    checker_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "c.yaml"
    cov = tmp_path / "cov.png"
    args = ["calibrate", "intrinsics", "--images", str(checker_dir), "--board", CHECKER]
    assert main([*args, "--out", str(out), "--coverage", str(cov)]) == 0
    text = capsys.readouterr().out
    for needle in (
        "fx = ",
        "fy = ",
        "cx = ",
        "cy = ",
        "distortion",
        "horizontal",
        "vertical",
        "diagonal",
        "RMS reprojection error",
        "view00.png",
        "tilt deg",
    ):
        assert needle in text
    assert cov.is_file()
    rms = float(re.search(r"RMS reprojection error ([0-9.]+) px", text).group(1))  # type: ignore[union-attr]
    assert rms < 0.3


def test_check_passes_on_new_views_and_fails_on_a_wrong_camera(
    calibrated: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    new = tmp_path / "new"
    new.mkdir()
    for i, img in enumerate(_render(CHECKER, 99, 0.5, 1.0, True, count=4)):
        cv2.imwrite(str(new / f"n{i}.png"), img)
    assert main(["calibrate", "check", "--camera", str(calibrated), "--images", str(new)]) == 0
    assert "PASS" in capsys.readouterr().out
    wrong = load_camera(calibrated)
    k = wrong.camera_matrix.copy()
    k[0, 0] *= 1.04
    k[1, 1] *= 1.04
    bad = tmp_path / "wrong.yaml"
    save_opencv_camera(bad, type(wrong)(k, wrong.dist_coeffs, wrong.image_size_wh))
    code = main(
        ["calibrate", "check", "--camera", str(bad), "--images", str(new), "--board", CHECKER]
    )
    assert code == 1
    text = capsys.readouterr().out
    assert "FAIL" in text and "differs from the file's by -3." in text, text


def test_intrinsics_from_a_live_source(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    video = tmp_path / "board.avi"
    frames = _render(CHARUCO, 3, 0.75, 1.5, False)
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter.fourcc(*"MJPG"), 10.0, (640, 480))
    assert writer.isOpened()
    for img in frames:
        for _ in range(2):  # repeated frames add nothing and must not be kept twice
            writer.write(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR))
    writer.release()
    out = tmp_path / "live.yaml"
    code = main(
        [
            "calibrate",
            "intrinsics",
            "--source",
            str(video),
            "--board",
            CHARUCO,
            "--out",
            str(out),
            "--views",
            "30",
        ]
    )
    assert code == 0
    captured = capsys.readouterr()
    assert "kept" in captured.err
    n_views = int(re.search(r"calibrated from (\d+) views", captured.out).group(1))  # type: ignore[union-attr]
    assert 5 <= n_views <= len(frames)
    cam = load_camera(out)
    assert cam.fx == pytest.approx(synth.true_camera().k[0, 0], rel=0.005)


def test_board_png_and_pdf_have_exact_sizes(tmp_path: Path) -> None:
    png = tmp_path / "board.png"
    assert (
        main(["calibrate", "board", "--type", "checkerboard", "--out", str(png), "--dpi", "200"])
        == 0
    )
    img = cv2.imread(str(png), cv2.IMREAD_GRAYSCALE)
    assert img is not None
    row = img[img.shape[0] // 2] < 128
    edges = np.flatnonzero(np.diff(row.astype(int)))
    square_px = np.diff(edges)
    assert np.allclose(square_px, 30.0 / 25.4 * 200, atol=1.0)  # 30 mm squares at 200 dpi
    assert Image.open(png).info["dpi"][0] == pytest.approx(200, abs=0.01)
    # The printed ChArUco page is found by the detector with all its corners.
    cpng = tmp_path / "charuco.png"
    assert main(["calibrate", "board", "--board", CHARUCO, "--dpi", "150", "--out", str(cpng)]) == 0
    page = cv2.imread(str(cpng), cv2.IMREAD_GRAYSCALE)
    assert page is not None
    view = BoardDetector(parse_board_spec(CHARUCO)).detect(np.asarray(page, dtype=np.uint8))
    assert view is not None and len(view.ids) == 24
    spacing = np.linalg.norm(view.corners_uv[view.ids == 0] - view.corners_uv[view.ids == 1])
    assert spacing == pytest.approx(30.0 / 25.4 * 150, abs=0.5)
    pdf = tmp_path / "board.pdf"
    pdf_args = ["calibrate", "board", "--board", CHARUCO, "--paper", "A4", "--dpi", "100"]
    assert main([*pdf_args, "--out", str(pdf)]) == 0
    box = re.search(rb"/MediaBox \[\s*0 0 ([0-9.]+) ([0-9.]+)", pdf.read_bytes())
    assert box is not None
    w_mm, h_mm = (float(v) * 25.4 / 72.0 for v in box.groups())
    assert sorted((round(w_mm), round(h_mm))) == [210, 297]


def test_fov_and_its_inverse(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "fov.yaml"
    assert (
        main(
            [
                "calibrate",
                "fov",
                "--width",
                "1280",
                "--height",
                "720",
                "--hfov",
                "20",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    f = 1280 / (2 * math.tan(math.radians(10.0)))
    assert f"fx = {f:.3f} px" in text
    assert load_camera(out).fx == pytest.approx(f)
    assert (
        main(["calibrate", "fov", "--width", "1280", "--height", "720", "--focal-px", f"{f:.6f}"])
        == 0
    )
    text = capsys.readouterr().out
    assert "horizontal 20.0000 deg" in text
    assert "vertical 11.3" in text  # 2 atan(360 / f)


def test_pose_writes_the_station_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    s = make_scene(11)
    cam_file = tmp_path / "camera.yaml"
    save_opencv_camera(cam_file, s.camera)
    thr = (35.17150, 128.94640, 9.8)
    end = pymap3d.aer2geodetic(185.0, 0.0, 1500.0, *thr)
    lines = [
        "name,lat_deg,lon_deg,height_m,u_px,v_px,role",
        f"thr,{thr[0]},{thr[1]},{thr[2]},,,threshold",
        f"far_end,{end[0]:.9f},{end[1]:.9f},{end[2]:.3f},,,runway_end",
    ]
    for n, g, uv in zip(s.names, s.lla, s.picked_uv, strict=True):
        lines.append(f"{n},{g[0]:.10f},{g[1]:.10f},{g[2]:.4f},{uv[0]:.3f},{uv[1]:.3f},")
    survey = tmp_path / "survey.csv"
    survey.write_text("\n".join(lines) + "\n")
    out = tmp_path / "station.yaml"
    code = main(
        [
            "calibrate",
            "pose",
            "--camera",
            str(cam_file),
            "--points",
            str(survey),
            "--out",
            str(out),
            "--glide-path",
            "3.2",
            "--name",
            "rwy19",
        ]
    )
    assert code == 0
    text = capsys.readouterr().out
    assert "err m" in text and "mark00" in text
    st = load_station(out)
    p = st.camera_pose.position
    d = geodetic_to_enu(s.position, np.array([p.lat_deg, p.lon_deg, p.height_m]))
    assert np.linalg.norm(d) < 0.1
    assert rotation_error_deg(st.camera_pose.r_enu_cam, s.r_enu_cam) < 0.05
    assert st.runway.heading_deg == pytest.approx(185.0, abs=1e-6)
    assert st.runway.length_m == pytest.approx(1500.0, abs=0.01)
    assert st.runway.glide_path_deg == 3.2 and st.name == "rwy19"


# ---- bad input: one line on stderr naming the problem, exit code 2 ------------------------


def _fails(argv: list[str], needle: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err, err
    assert len(err.strip().splitlines()) == 1


def test_folder_without_images(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "notes.txt").write_text("no pictures here")
    _fails(
        [
            "calibrate",
            "intrinsics",
            "--images",
            str(tmp_path),
            "--board",
            CHECKER,
            "--out",
            str(tmp_path / "c.yaml"),
        ],
        "no images in",
        capsys,
    )


def test_images_of_different_sizes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cv2.imwrite(str(tmp_path / "a.png"), np.zeros((480, 640), np.uint8))
    cv2.imwrite(str(tmp_path / "b.png"), np.zeros((720, 1280), np.uint8))
    _fails(
        [
            "calibrate",
            "intrinsics",
            "--images",
            str(tmp_path),
            "--board",
            CHECKER,
            "--out",
            str(tmp_path / "c.yaml"),
        ],
        "images of different sizes: b.png is 1280x720",
        capsys,
    )


def test_no_board_in_any_view(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rng = np.random.default_rng(0)
    for i in range(3):
        cv2.imwrite(str(tmp_path / f"{i}.png"), rng.integers(0, 255, (240, 320), dtype=np.uint8))
    _fails(
        [
            "calibrate",
            "intrinsics",
            "--images",
            str(tmp_path),
            "--board",
            CHARUCO,
            "--out",
            str(tmp_path / "c.yaml"),
        ],
        "found in any of the 3 images",
        capsys,
    )


def test_too_few_views_says_how_many_more(
    checker_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for name in sorted(p.name for p in checker_dir.iterdir())[:3]:
        (tmp_path / name).write_bytes((checker_dir / name).read_bytes())
    _fails(
        [
            "calibrate",
            "intrinsics",
            "--images",
            str(tmp_path),
            "--board",
            CHECKER,
            "--out",
            str(tmp_path / "c.yaml"),
        ],
        "need >= 5 board views, got 3",
        capsys,
    )
    assert (
        main(
            [
                "calibrate",
                "intrinsics",
                "--images",
                str(tmp_path),
                "--board",
                CHECKER,
                "--out",
                str(tmp_path / "c.yaml"),
            ]
        )
        == 2
    )
    assert "add 2 more views" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("spec", "needle"),
    [
        ("checkerboard:9x6", "unknown board spec"),
        ("hexagon:3x3:10", "unknown board spec"),
        ("charuco:7x5:30:22:DICT_9X9_1", "unknown ArUco dictionary"),
        ("checkerboard:9xsix:30", "must look like 9x6"),
        ("charuco:7x5:20:22:DICT_5X5_100", "smaller"),
    ],
    ids=["short", "kind", "dictionary", "grid", "marker-too-big"],
)
def test_unknown_board_spec(
    spec: str, needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _fails(
        ["calibrate", "board", "--board", spec, "--out", str(tmp_path / "b.png")], needle, capsys
    )


def _survey(tmp_path: Path, rows: list[str]) -> list[str]:
    s = make_scene(11)
    cam_file = tmp_path / "camera.yaml"
    save_opencv_camera(cam_file, s.camera)
    path = tmp_path / "survey.csv"
    path.write_text("name,lat_deg,lon_deg,height_m,u_px,v_px\n" + "\n".join(rows) + "\n")
    return [
        "calibrate",
        "pose",
        "--camera",
        str(cam_file),
        "--points",
        str(path),
        "--out",
        str(tmp_path / "st.yaml"),
        "--threshold-lat",
        "35.17",
        "--threshold-lon",
        "128.94",
        "--threshold-height",
        "10",
        "--runway-heading",
        "185",
    ]


def test_degenerate_survey_too_few_points(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    s = make_scene(11)
    rows = [
        f"{n},{g[0]},{g[1]},{g[2]},{u[0]},{u[1]}"
        for n, g, u in list(zip(s.names, s.lla, s.picked_uv, strict=True))[:3]
    ]
    _fails(_survey(tmp_path, rows), "need >= 4 surveyed points with pixel positions, got 3", capsys)


def test_degenerate_survey_collinear(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rows = [
        f"p{i},{35.17 + 1e-4 * i},{128.94 + 2e-4 * i},10.0,{100 + 80 * i},{300 + 9 * i}"
        for i in range(6)
    ]
    _fails(_survey(tmp_path, rows), "collinear", capsys)


def test_bad_input_exit_code_from_the_console(tmp_path: Path) -> None:
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "service",
            "calibrate",
            "intrinsics",
            "--images",
            str(tmp_path),
            "--board",
            "checkerboard:nine:30",
            "--out",
            str(tmp_path / "c.yaml"),
        ],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert out.returncode == 2
    assert "board spec 'checkerboard:nine:30'" in out.stderr


def test_pose_refine_focal_writes_a_corrected_camera(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    s = make_scene(11)
    k = s.camera.camera_matrix.copy()
    k[0, 0] *= 1.02
    k[1, 1] *= 1.02
    wrong = tmp_path / "wrong.yaml"
    save_opencv_camera(wrong, type(s.camera)(k, s.camera.dist_coeffs, s.camera.image_size_wh))
    rows = [
        f"{n},{g[0]:.10f},{g[1]:.10f},{g[2]:.4f},{u[0]:.3f},{u[1]:.3f}"
        for n, g, u in zip(s.names, s.lla, s.picked_uv, strict=True)
    ]
    argv = _survey(tmp_path, rows)
    argv[argv.index("--camera") + 1] = str(wrong)
    assert main([*argv, "--refine-focal"]) == 0
    assert "focal length from 16 landmarks" in capsys.readouterr().out
    fixed = load_camera(tmp_path / "wrong_survey.yaml")
    assert fixed.fx == pytest.approx(s.camera.fx, rel=0.001)
    st = load_station(tmp_path / "st.yaml")
    p = st.camera_pose.position
    d = geodetic_to_enu(s.position, np.array([p.lat_deg, p.lon_deg, p.height_m]))
    assert np.linalg.norm(d) < 0.1
    _fails([*argv, "--camera-out", str(tmp_path / "x.yaml")], "--camera-out needs", capsys)


def test_check_and_board_need_a_board(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cam = tmp_path / "plain.yaml"
    save_opencv_camera(cam, make_scene(11).camera)  # no calibration_board note
    cv2.imwrite(str(tmp_path / "a.png"), np.zeros((720, 1280), np.uint8))
    _fails(
        ["calibrate", "check", "--camera", str(cam), "--images", str(tmp_path)],
        "does not name its board: pass --board SPEC",
        capsys,
    )
    _fails(
        ["calibrate", "board", "--out", str(tmp_path / "b.png")], "give --type or --board", capsys
    )
    _fails(
        ["calibrate", "board", "--type", "charuco", "--board", CHECKER, "--out", "b.png"],
        "--type charuco contradicts",
        capsys,
    )
