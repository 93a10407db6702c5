"""`runway-tracker simulate`: real files written, the video decoded by OpenCV, bad input."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from pymavlink import mavutil

from calibration.camera_file import load_camera
from calibration.station import geodetic_to_camera, load_station
from service.cli import main
from service.geometry.pinhole import project_points

N_FRAMES = 8


@pytest.fixture(scope="module")
def sim_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sim") / "run"
    code = main(
        [
            "simulate",
            "approach",
            "--out",
            str(out),
            "--seed",
            "7",
            "--frames",
            str(N_FRAMES),
            "--start-range-m",
            "1000",
        ]
    )
    assert code == 0
    return out


def _truth(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_writes_every_output(sim_dir: Path) -> None:
    for name in (
        "video.mp4",
        "camera.yaml",
        "station.yaml",
        "truth.csv",
        "scenario.json",
        "gps.csv",
        "flight.tlog",
    ):
        assert (sim_dir / name).stat().st_size > 0, name
    meta = json.loads((sim_dir / "scenario.json").read_text(encoding="utf-8"))
    assert meta["scenario"]["name"] == "approach"
    assert meta["scenario"]["seed"] == 7
    assert meta["frames"] == N_FRAMES


def test_video_decodes_with_the_camera_size(sim_dir: Path) -> None:
    cam = load_camera(sim_dir / "camera.yaml")
    cap = cv2.VideoCapture(str(sim_dir / "video.mp4"))
    n = 0
    try:
        while True:
            ok, img = cap.read()
            if not ok:
                break
            assert img.shape == (cam.image_size_wh[1], cam.image_size_wh[0], 3)
            n += 1
    finally:
        cap.release()
    assert n == N_FRAMES
    assert cam.hfov_deg == pytest.approx(20.0)


def test_truth_is_consistent_with_camera_model(sim_dir: Path) -> None:
    cam = load_camera(sim_dir / "camera.yaml")
    rows = _truth(sim_dir / "truth.csv")
    assert len(rows) == N_FRAMES
    for r in rows:
        pos = np.array([float(r["x_m"]), float(r["y_m"]), float(r["z_m"])])
        assert float(r["range_m"]) == pytest.approx(np.linalg.norm(pos), rel=1e-6)
        assert r["visible"] == "1"
        # the tips' midpoint projects close to the projected midpoint; span ~ f b / z
        uv_mid = project_points(cam, pos[None, :])[0]
        tips = np.array(
            [
                [float(r["tip_left_u"]), float(r["tip_left_v"])],
                [float(r["tip_right_u"]), float(r["tip_right_v"])],
            ]
        )
        assert np.linalg.norm(tips.mean(axis=0) - uv_mid) < 0.5
        assert float(r["span_px"]) == pytest.approx(cam.fx * 8.5 / pos[2], rel=0.08)
    times = [float(r["time_s"]) for r in rows]
    assert np.allclose(np.diff(times), 1 / 30.0, atol=1e-5)


def test_aircraft_is_drawn_where_truth_says(sim_dir: Path) -> None:
    rows = _truth(sim_dir / "truth.csv")
    cap = cv2.VideoCapture(str(sim_dir / "video.mp4"))
    ok, img = cap.read()
    cap.release()
    assert ok
    grey = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY).astype(np.float64)
    u = round(float(rows[0]["tip_left_u"]) + float(rows[0]["tip_right_u"])) // 2
    v = round(float(rows[0]["tip_left_v"]) + float(rows[0]["tip_right_v"])) // 2
    patch = grey[v - 4 : v + 5, u - 4 : u + 5]
    far = grey[v - 40 : v - 31, u - 4 : u + 5]
    assert abs(patch.mean() - far.mean()) > 8.0  # the aircraft differs from the sky


def test_gps_log_and_tlog_agree_with_truth(sim_dir: Path) -> None:
    station = load_station(sim_dir / "station.yaml")
    meta = json.loads((sim_dir / "scenario.json").read_text(encoding="utf-8"))
    offset = meta["scenario"]["gps_clock_offset_s"]
    truth = _truth(sim_dir / "truth.csv")
    t_truth = np.array([float(r["time_s"]) for r in truth])
    pos_truth = np.array([[float(r[k]) for k in ("x_m", "y_m", "z_m")] for r in truth])
    gps = _truth(sim_dir / "gps.csv")
    lla = np.array([[float(r["lat_deg"]), float(r["lon_deg"]), float(r["height_m"])] for r in gps])
    t_gps = np.array([float(r["time_s"]) for r in gps]) - offset
    pos_gps = geodetic_to_camera(station, lla)
    inside = (t_gps >= t_truth[0]) & (t_gps <= t_truth[-1])
    assert inside.sum() >= 1
    for t, p in zip(t_gps[inside], pos_gps[inside], strict=True):
        ref = np.array([np.interp(t, t_truth, pos_truth[:, k]) for k in range(3)])
        assert np.linalg.norm(p - ref) < 10.0  # GPS error, metres
    mlog = mavutil.mavlink_connection(str(sim_dir / "flight.tlog"))
    msgs = []
    while (m := mlog.recv_match(type="GLOBAL_POSITION_INT")) is not None:
        msgs.append(m)
    assert len(msgs) == len(gps)
    assert msgs[0].lat == round(lla[0, 0] * 1e7)
    assert msgs[0].time_boot_ms == round(float(gps[0]["time_s"]) * 1000)


def test_same_seed_same_frames(tmp_path: Path, sim_dir: Path) -> None:
    out = tmp_path / "again"
    assert (
        main(
            [
                "simulate",
                "approach",
                "--out",
                str(out),
                "--seed",
                "7",
                "--frames",
                "2",
                "--start-range-m",
                "1000",
            ]
        )
        == 0
    )
    a = _truth(sim_dir / "truth.csv")[:2]
    b = _truth(out / "truth.csv")
    assert a == b


def test_unknown_scenario_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "barrel-roll", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "unknown scenario 'barrel-roll'" in err and "approach" in err


def test_out_dir_under_a_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "file"
    f.write_text("x", encoding="utf-8")
    assert main(["simulate", "approach", "--out", str(f / "run"), "--frames", "1"]) == 2
    err = capsys.readouterr().err
    assert "output folder" in err and "not writable" in err


def test_out_dir_that_is_a_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "file"
    f.write_text("x", encoding="utf-8")
    assert main(["simulate", "approach", "--out", str(f), "--frames", "1"]) == 2
    assert "not writable" in capsys.readouterr().err


def test_bad_frames_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "approach", "--out", str(tmp_path / "r"), "--frames", "0"]) == 2
    assert "--frames must be >= 1" in capsys.readouterr().err


def test_attitude_and_colour_options(tmp_path: Path) -> None:
    out = tmp_path / "opts"
    assert (
        main(
            [
                "simulate",
                "crab",
                "--out",
                str(out),
                "--frames",
                "1",
                "--crab-deg",
                "20",
                "--bank-deg",
                "30",
                "--colour",
                "40,40,200",
                "--wingspan-m",
                "10",
            ]
        )
        == 0
    )
    sc = json.loads((out / "scenario.json").read_text(encoding="utf-8"))["scenario"]
    assert sc["crab_deg"] == 20 and sc["bank_deg"] == 30 and sc["wingspan_m"] == 10
    assert sc["colour_bgr"] == [40, 40, 200]
    row = _truth(out / "truth.csv")[0]
    assert abs(float(row["bank_deg"]) - 30.0) < 5.0
    assert abs(float(row["yaw_rel_los_deg"])) > 14.0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--crab-deg", "60"], "crab angle must be within +-45 deg"),
        (["--wingspan-m", "-2"], "wingspan must be a positive number"),
        (["--colour", "1,2"], "expected B,G,R"),
        (["--colour", "0,0,300"], "colour must be three numbers 0..255"),
        (["--gain-steps", "3-1.2"], "expected T:G pairs"),
        (["--gain-steps", "3:x"], "expected T:G pairs"),
        (["--gain-steps", "3:0"], "gain steps must be (t_s, gain) pairs, gain 0.05..20"),
        (["--gain-steps", "3:1.2,2:1.0"], "gain steps must be in increasing time"),
    ],
    ids=[
        "crab",
        "wingspan",
        "colour-count",
        "colour-range",
        "gain-sep",
        "gain-number",
        "gain-zero",
        "gain-order",
    ],
)
def test_bad_options_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], message: str
) -> None:
    assert (
        _exit_code(["simulate", "approach", "--out", str(tmp_path / "x"), "--frames", "1", *args])
        == 2
    )
    assert message in capsys.readouterr().err


def test_gain_steps_scale_the_whole_image(tmp_path: Path) -> None:
    # The same run with and without a step at 0.1 s: before it the frames are the same, after
    # it every unclipped pixel is ~1.2 times as bright.
    def frames(out: Path, *extra: str) -> list[np.ndarray]:
        argv = ["simulate", "approach", "--out", str(out), "--seed", "7", "--frames", "6",
                "--start-range-m", "1000", "--codec", "ffv1", *extra]  # fmt: skip
        assert main(argv) == 0
        cap = cv2.VideoCapture(str(out / "video.avi"))
        got = []
        while (ok_img := cap.read())[0]:
            got.append(cv2.cvtColor(ok_img[1], cv2.COLOR_BGR2GRAY).astype(np.float64))
        cap.release()
        return got

    plain = frames(tmp_path / "plain")
    stepped = frames(tmp_path / "step", "--gain-steps", "0.1:1.2")
    assert len(plain) == len(stepped) == 6
    assert np.array_equal(plain[0], stepped[0]) and np.array_equal(plain[2], stepped[2])
    sc = json.loads((tmp_path / "step" / "scenario.json").read_text(encoding="utf-8"))
    assert sc["scenario"]["sensor"]["gain_steps"] == [[0.1, 1.2]]
    for a, b in zip(plain[3:], stepped[3:], strict=True):
        ok = (a > 40) & (b < 250)
        assert np.median(b[ok] / a[ok]) == pytest.approx(1.2, abs=0.01)


def _exit_code(argv: list[str]) -> int:
    """main()'s return code, or argparse's exit code for a usage error."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
