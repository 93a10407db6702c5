"""Reading track, truth, GPS CSV and tlog files: every malformed input names what is wrong."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from service.errors import InputError
from service.evaluation.inputs import (
    FrameTruth,
    GpsTruth,
    load_tlog,
    load_track,
    load_truth,
)

TRACK_HEAD = "frame,time_s,valid,range_m,x_m,y_m,z_m\n"
TRUTH_HEAD = "frame,time_s,x_m,y_m,z_m,range_m,visible\n"


def _write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def test_track_reads_valid_and_invalid_rows(tmp_path: Path) -> None:
    p = _write(
        tmp_path, "t.csv", TRACK_HEAD + "0,0.0,1,,3,4,0\n1,0.1,0,,,,\n2,0.2,true,5.5,1,2,3\n"
    )
    tr = load_track(p)
    assert list(tr.frame) == [0, 1, 2]
    assert list(tr.valid) == [True, False, True]
    assert tr.range_m[0] == pytest.approx(5.0)  # empty range -> norm of the position
    assert tr.range_m[2] == pytest.approx(5.5)
    assert np.isnan(tr.pos_m[1]).all()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("frame,time_s\n0,0\n", "missing column(s) valid, range_m, x_m, y_m, z_m"),
        (TRACK_HEAD, "has no rows"),
        (TRACK_HEAD + "0.5,0,1,1,1,1,1\n", "column frame must be an integer"),
        (TRACK_HEAD + "0,,1,1,1,1,1\n", "every row needs a time_s"),
        (TRACK_HEAD + "0,0,1,1,x,1,1\n", "line 2: column x_m is not a number: 'x'"),
        ("", "missing column(s)"),
    ],
    ids=["columns", "no-rows", "frame", "time", "number", "empty"],
)
def test_bad_track(tmp_path: Path, text: str, message: str) -> None:
    with pytest.raises(InputError, match=message.replace("(", r"\(").replace(")", r"\)")):
        load_track(_write(tmp_path, "t.csv", text))


def test_track_not_found_and_not_text(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="track CSV file not found"):
        load_track(tmp_path / "nope.csv")
    p = tmp_path / "bin.csv"
    p.write_bytes(b"\xff\xfe\x00\x81" * 10)
    with pytest.raises(InputError, match="not a readable CSV"):
        load_track(p)


def test_truth_csv_and_gps_csv_are_told_apart(tmp_path: Path) -> None:
    t = load_truth(_write(tmp_path, "truth.csv", TRUTH_HEAD + "0,0,1,2,3,3.74,1\n"))
    assert isinstance(t, FrameTruth) and bool(t.visible[0])
    g = load_truth(
        _write(tmp_path, "gps.csv", "time_s,lat_deg,lon_deg,alt_msl_m\n2,35,128,10\n1,35,128,11\n")
    )
    assert isinstance(g, GpsTruth) and g.height_is_msl
    assert list(g.t_s) == [1.0, 2.0]  # sorted by time


@pytest.mark.parametrize(
    ("name", "text", "message"),
    [
        ("truth.csv", "frame,time_s,x_m\n0,0,1\n", "truth CSV .* missing column"),
        ("truth.csv", TRUTH_HEAD, "has no rows"),
        ("gps.csv", "time_s,lat_deg,lon_deg\n0,35,128\n", "needs a height column"),
        ("gps.csv", "time_s,lat_deg,lon_deg,height_m\n0,35,128,10\n", "1 usable position"),
        ("x.csv", "a,b\n1,2\n", "neither a truth CSV"),
    ],
    ids=["truth-columns", "truth-rows", "gps-height", "gps-one-fix", "unknown"],
)
def test_bad_truth(tmp_path: Path, name: str, text: str, message: str) -> None:
    with pytest.raises(InputError, match=message):
        load_truth(_write(tmp_path, name, text))


def _tlog(path: Path, fixes: list[tuple[int, int, int, int]]) -> Path:
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    with path.open("wb") as fh:
        for k, (t_ms, lat, lon, alt) in enumerate(fixes):
            stamp = struct.pack(">Q", 1_700_000_000_000_000 + k * 200_000)
            msg = mavlink.MAVLink_global_position_int_message(t_ms, lat, lon, alt, 0, 0, 0, 0, 0)
            fh.write(stamp + msg.pack(mav))
    return path


def test_tlog_fixes_and_no_fix_rows(tmp_path: Path) -> None:
    p = _tlog(
        tmp_path / "f.tlog",
        [(1000, 0, 0, 0), (1200, 351795000, 1289382000, 5000), (1400, 351795100, 1289382100, 5500)],
    )
    g = load_tlog(p)
    assert list(g.t_s) == [1.2, 1.4]  # the (0, 0) no-fix message is skipped
    assert g.lla[0] == pytest.approx([35.1795, 128.9382, 5.0])
    assert g.height_is_msl


def test_bad_tlogs(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="tlog file not found"):
        load_tlog(tmp_path / "none.tlog")
    junk = tmp_path / "junk.tlog"
    junk.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(InputError, match="no GLOBAL_POSITION_INT"):
        load_tlog(junk)
    one = _tlog(tmp_path / "one.tlog", [(1000, 351795000, 1289382000, 5000)])
    with pytest.raises(InputError, match="1 usable position fixes, need >= 2"):
        load_tlog(one)


def test_measurement_columns(tmp_path: Path) -> None:
    head = TRACK_HEAD.strip() + ",meas_x_m,meas_y_m,meas_z_m,meas_range_m\n"
    p = _write(tmp_path, "t.csv", head + "0,0.0,0,,,,,3,4,0,5\n1,0.1,1,1,1,1,1,,,,\n")
    tr = load_track(p, measurements=True)
    assert list(tr.valid) == [True, False]  # a measurement counts whatever `valid` says
    assert tr.pos_m[0] == pytest.approx([3, 4, 0]) and tr.range_m[0] == 5
    with pytest.raises(InputError, match=r"missing column\(s\) meas_x_m"):
        load_track(_write(tmp_path, "u.csv", TRACK_HEAD + "0,0,1,1,1,1,1\n"), measurements=True)
