"""`runway-tracker evaluate` on real simulator output: truth CSV, GPS CSV and tlog; bad input."""

from __future__ import annotations

import csv
import json
import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from service.cli import main
from service.evaluation.tables import METRIC_KEYS
from service.sim.output import simulate_to_dir
from service.sim.scenario import make_scenario

BAND_KEYS = ["<300", "300-800", "800-1500", "1500-2500", "<2000", "all"]
SCALE = 1.01  # the fabricated track reads 1 % long


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("eval") / "sim"
    # 1 frame per second over the whole approach keeps the render short
    sc = make_scenario("approach", seed=4, fps=1.0)
    simulate_to_dir(sc, out)
    return out


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def track_csv(run_dir: Path) -> Path:
    """A fabricated track: truth scaled by SCALE plus 0.5 % noise, valid when visible,
    one frame in 20 missing; raw measurements 5 % long on every frame."""
    rng = np.random.default_rng(9)
    path = run_dir / "track.csv"
    with path.open("w", newline="", encoding="utf-8") as fh:
        wr = csv.writer(fh)
        wr.writerow(["frame", "time_s", "valid", "range_m", "x_m", "y_m", "z_m", "status",
                     "meas_x_m", "meas_y_m", "meas_z_m", "meas_range_m"])  # fmt: skip
        for r in _rows(run_dir / "truth.csv"):
            f = int(r["frame"])
            ok = r["visible"] == "1" and f % 20 != 3
            q = np.array([float(r[k]) for k in ("x_m", "y_m", "z_m")]) * 1.05
            meas = [*(f"{v:.3f}" for v in q), f"{np.linalg.norm(q):.3f}"]
            if not ok:
                wr.writerow([f, r["time_s"], 0, "", "", "", "", "searching", *meas])
                continue
            p = np.array([float(r[k]) for k in ("x_m", "y_m", "z_m")]) * SCALE
            p *= 1 + rng.normal(0, 0.005)
            pos = [f"{v:.3f}" for v in p]
            wr.writerow([f, r["time_s"], 1, f"{np.linalg.norm(p):.3f}", *pos, "confirmed", *meas])
    return path


def test_truth_csv_tables(
    run_dir: Path, track_csv: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    js = tmp_path / "m.json"
    code = main(
        [
            "evaluate",
            "--track",
            str(track_csv),
            "--truth",
            str(run_dir / "truth.csv"),
            "--out",
            str(tmp_path / "ev"),
            "--json",
            str(js),
        ]
    )
    assert code == 0
    doc = json.loads(js.read_text(encoding="utf-8"))
    assert list(doc) == ["bands"]
    assert list(doc["bands"]) == BAND_KEYS
    for band in doc["bands"].values():
        assert list(band) == list(METRIC_KEYS)
    allb = doc["bands"]["all"]
    assert allb["detection_rate"] == pytest.approx(0.95, abs=0.02)
    assert allb["range_mean_abs_pct"] == pytest.approx(1.0, abs=0.3)
    assert allb["wild_rate"] == 0.0
    # z error is the 1 % scale of z: mean over the band ~ 0.01 * mean z
    z = np.array([float(r["z_m"]) for r in _rows(run_dir / "truth.csv")])
    assert doc["bands"]["all"]["z_mean_m"] == pytest.approx(0.01 * z.mean(), rel=0.2)
    for name in (
        "range_time.png",
        "range_error.png",
        "axes_time.png",
        "plan_profile.png",
        "aligned.csv",
        "metrics.json",
    ):
        assert (tmp_path / "ev" / name).stat().st_size > 0
    out = capsys.readouterr().out
    assert "1500-2500" in out and "r_rmse" in out


@pytest.mark.parametrize("truth_name", ["gps.csv", "flight.tlog"])
def test_gps_truth_with_estimated_clock_offset(
    run_dir: Path,
    track_csv: Path,
    tmp_path: Path,
    truth_name: str,
    capsys: pytest.CaptureFixture[str],
) -> None:
    js = tmp_path / "m.json"
    code = main(
        [
            "evaluate",
            "--track",
            str(track_csv),
            "--truth",
            str(run_dir / truth_name),
            "--camera-pose",
            str(run_dir / "station.yaml"),
            "--camera",
            str(run_dir / "camera.yaml"),
            "--out",
            str(tmp_path / "ev"),
            "--json",
            str(js),
        ]
    )
    assert code == 0
    align = json.loads((tmp_path / "ev" / "alignment.json").read_text(encoding="utf-8"))
    true_offset = json.loads((run_dir / "scenario.json").read_text(encoding="utf-8"))["scenario"][
        "gps_clock_offset_s"
    ]
    assert align["clock_offset_s"] == pytest.approx(true_offset, abs=0.25)
    assert "estimated" in capsys.readouterr().out
    b = json.loads(js.read_text(encoding="utf-8"))["bands"]
    # GPS truth adds ~1.5 m horizontal error: the 1 % scale still dominates far out
    assert b["all"]["range_mean_abs_pct"] == pytest.approx(1.0, abs=0.4)
    assert b["<300"]["n_visible"] > 0


def test_measurements_option_scores_the_raw_columns(
    run_dir: Path, track_csv: Path, tmp_path: Path
) -> None:
    js = tmp_path / "m.json"
    assert (
        main(
            [
                "evaluate",
                "--track",
                str(track_csv),
                "--truth",
                str(run_dir / "truth.csv"),
                "--measurements",
                "--out",
                str(tmp_path / "ev"),
                "--json",
                str(js),
            ]
        )
        == 0
    )
    b = json.loads(js.read_text(encoding="utf-8"))["bands"]["all"]
    assert b["detection_rate"] == 1.0
    assert b["range_mean_abs_pct"] == pytest.approx(5.0, abs=0.05)


def test_given_clock_offset_is_used(run_dir: Path, track_csv: Path, tmp_path: Path) -> None:
    code = main(
        [
            "evaluate",
            "--track",
            str(track_csv),
            "--truth",
            str(run_dir / "gps.csv"),
            "--camera-pose",
            str(run_dir / "station.yaml"),
            "--clock-offset",
            "95.35",
            "--out",
            str(tmp_path / "ev"),
        ]
    )
    assert code == 0
    align = json.loads((tmp_path / "ev" / "alignment.json").read_text(encoding="utf-8"))
    assert align["clock_offset_s"] == 95.35 and align["clock_offset_estimated"] is False


def _argv(track: Path, truth: Path, out: Path, *extra: str) -> list[str]:
    """`runway-tracker evaluate` arguments for a track, a truth and an output folder."""
    return ["evaluate", "--track", str(track), "--truth", str(truth), "--out", str(out), *extra]


def _fail(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    assert main(argv) == 2
    return capsys.readouterr().err


def test_track_missing_columns(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "t.csv"
    bad.write_text("frame,time_s,x_m\n0,0.0,1.0\n", encoding="utf-8")
    err = _fail(
        _argv(bad, run_dir / "truth.csv", tmp_path / "o"),
        capsys,
    )
    assert "missing column(s) valid, range_m, y_m, z_m" in err


def test_tlog_without_position_messages(
    run_dir: Path, track_csv: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    tlog = tmp_path / "hb.tlog"
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    with tlog.open("wb") as fh:
        for k in range(5):
            hb = mavlink.MAVLink_heartbeat_message(1, 0, 0, 0, 4, 3)
            fh.write(struct.pack(">Q", 1_700_000_000_000_000 + k * 1_000_000) + hb.pack(mav))
    err = _fail(
        [
            "evaluate",
            "--track",
            str(track_csv),
            "--truth",
            str(tlog),
            "--camera-pose",
            str(run_dir / "station.yaml"),
            "--out",
            str(tmp_path / "o"),
        ],
        capsys,
    )
    assert "no GLOBAL_POSITION_INT" in err


def test_gps_without_camera_pose(
    run_dir: Path, track_csv: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    err = _fail(
        _argv(track_csv, run_dir / "gps.csv", tmp_path / "o"),
        capsys,
    )
    assert "--camera-pose" in err


def test_unwritable_out_dir(
    run_dir: Path, track_csv: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / "file"
    f.write_text("", encoding="utf-8")
    err = _fail(
        _argv(track_csv, run_dir / "truth.csv", f / "o"),
        capsys,
    )
    assert "not writable" in err


def test_missing_truth_file(
    track_csv: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    err = _fail(
        _argv(track_csv, tmp_path / "none.csv", tmp_path / "o"),
        capsys,
    )
    assert "not found" in err


def test_unrecognised_truth_csv(
    track_csv: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    other = tmp_path / "other.csv"
    other.write_text("a,b\n1,2\n", encoding="utf-8")
    err = _fail(
        _argv(track_csv, other, tmp_path / "o"),
        capsys,
    )
    assert "neither a truth CSV" in err


def test_non_numeric_cell(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "t.csv"
    bad.write_text("frame,time_s,valid,range_m,x_m,y_m,z_m\n0,0.0,1,abc,1,2,3\n", encoding="utf-8")
    err = _fail(
        _argv(bad, run_dir / "truth.csv", tmp_path / "o"),
        capsys,
    )
    assert "line 2: column range_m is not a number" in err


def test_clock_offset_with_truth_csv(
    run_dir: Path, track_csv: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    err = _fail(
        [
            "evaluate",
            "--track",
            str(track_csv),
            "--truth",
            str(run_dir / "truth.csv"),
            "--clock-offset",
            "1.0",
            "--out",
            str(tmp_path / "o"),
        ],
        capsys,
    )
    assert "--clock-offset applies to GPS truth" in err


def _long_track(run_dir: Path, path: Path, column: str, frac: Callable[[int], float]) -> int:
    """A track SCALE long on every visible frame, with `column` = frac(frame) x the true
    range; returns the number of valid rows written."""
    n = 0
    with path.open("w", newline="", encoding="utf-8") as fh:
        wr = csv.writer(fh)
        wr.writerow(["frame", "time_s", "valid", "range_m", "x_m", "y_m", "z_m", column])
        for r in _rows(run_dir / "truth.csv"):
            f = int(r["frame"])
            if r["visible"] != "1":
                wr.writerow([f, r["time_s"], 0, "", "", "", "", ""])
                continue
            p = np.array([float(r[k]) for k in ("x_m", "y_m", "z_m")]) * SCALE
            value = frac(f) * float(r["range_m"])
            wr.writerow([f, r["time_s"], 1, f"{np.linalg.norm(p):.6f}",
                         *(f"{v:.6f}" for v in p), f"{value:.6f}"])  # fmt: skip
            n += 1
    return n


def _evaluate_all_band(run_dir: Path, track: Path, out_dir: Path) -> dict[str, Any]:
    js = out_dir.with_suffix(".json")
    code = main(["evaluate", "--track", str(track), "--truth", str(run_dir / "truth.csv"),
                 "--out", str(out_dir), "--json", str(js)])  # fmt: skip
    assert code == 0
    band: dict[str, Any] = json.loads(js.read_text(encoding="utf-8"))["bands"]["all"]
    return band


def test_truth_csv_integrity_against_the_protection_level(run_dir: Path, tmp_path: Path) -> None:
    """A track 1 % long everywhere whose protection level is 2 % of the range, except on
    every tenth frame (0.5 %): exactly those frames are integrity failures, at 2 x PL."""
    path = tmp_path / "track_pl.csv"
    _long_track(run_dir, path, "protection_level_m", lambda f: 0.005 if f % 10 == 0 else 0.02)
    want = sum(r["visible"] == "1" and int(r["frame"]) % 10 == 0
               for r in _rows(run_dir / "truth.csv"))  # fmt: skip
    allb = _evaluate_all_band(run_dir, path, tmp_path / "ev")
    assert want > 0
    assert allb["over_pl_count"] == want
    assert allb["max_error_over_pl"] == pytest.approx(2.0, rel=1e-3)


def test_truth_csv_coverage_of_the_reported_range_sigma(
    run_dir: Path, track_csv: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A track 1 % long everywhere whose reported range sigma is 1 % of the range, except on
    every fourth frame (0.4 %): those frames fall outside 2 sigma, the rest inside. The
    error is the same on every frame, so its samples are few and the interval wide."""
    path = tmp_path / "track_sigma.csv"
    n = _long_track(run_dir, path, "sigma_track_range_m", lambda f: 0.004 if f % 4 == 0 else 0.01)
    outside = sum(r["visible"] == "1" and int(r["frame"]) % 4 == 0
                  for r in _rows(run_dir / "truth.csv"))  # fmt: skip
    allb = _evaluate_all_band(run_dir, path, tmp_path / "ev")
    assert 0 < outside < n
    assert allb["cover2_range"] == pytest.approx((n - outside) / n, abs=1e-9)
    assert 1.0 <= allb["cover2_samples"] <= n
    assert allb["cover2_low"] <= allb["cover2_range"] <= allb["cover2_high"]
    out = capsys.readouterr().out
    assert "2sig" in out and "indep" in out
    # Without the column there is nothing to score.
    assert _evaluate_all_band(run_dir, track_csv, tmp_path / "ev2")["cover2_range"] is None
