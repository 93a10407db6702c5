"""The recorder on real SQLite files: durability settings, sessions, exports, frames, replay."""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import sqlite3
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from calibration.camera_file import CameraIntrinsics
from calibration.station import CameraPose, Station, camera_up, rotation_enu_from_camera
from service.adapters.recorder import (
    ROW_COLUMNS,
    Recorder,
    RecordingReader,
    SessionPolicy,
    TrackRow,
    export_csv,
    export_geojson,
    export_kml,
    row_from,
)
from service.commands.replay import chain_from_setup
from service.errors import InputError
from service.frame import Frame
from service.guidance.compute import guidance_from_track
from service.pipeline import UNMEASURED_CRAB_DEG, ChainConfig, with_speed_range
from service.runtime import setup_json, station_chain
from service.settings import default_station
from service.tracking.filter import ApproachFilter
from service.tracking.output import TrackOutput, TrackStatus

STATION = default_station()
BARE = ChainConfig(wingspan_m=8.5)
CAM = CameraIntrinsics.from_fov(320, 180, 20.0)


def _out(seq: int, *, valid: bool = True) -> TrackOutput:
    p = np.array((5.0, -20.0, 1000.0 - 10.0 * seq))
    return TrackOutput(
        seq=seq,
        t_s=100.0 + seq / 30.0,
        valid=valid,
        status=TrackStatus.CONFIRMED if valid else TrackStatus.COASTING,
        pos_cam_m=p,
        vel_cam_mps=np.array([0.0, 0.5, -50.0]),
        cov_cam_m2=np.diag([0.2, 0.2, 25.0]),
        protection_level_m=25.0,
    )


def _row(seq: int, valid: bool = True) -> TrackRow:
    out = _out(seq, valid=valid)
    return row_from(out, guidance_from_track(out, STATION), 1.7e9 + seq / 30.0)


def test_writer_uses_wal_and_synchronous_full(tmp_path: Path) -> None:
    with Recorder(tmp_path / "r.sqlite") as rec:
        assert rec.pragmas() == {"journal_mode": "wal", "synchronous": 2}


def test_rows_of_a_session_round_trip(tmp_path: Path) -> None:
    db = tmp_path / "r.sqlite"
    with Recorder(db) as rec:
        assert rec.record(_row(0)) is False  # no session open: nothing recorded
        sid = rec.start_session("approach", "test", setup_json(STATION, CAM, BARE))
        for i in range(10):
            assert rec.record(_row(i, valid=i % 3 != 0))
        rec.stop_session()
    reader = RecordingReader(db)
    [info] = reader.sessions()
    assert (info.id, info.rows, info.valid_rows, info.frames) == (sid, 10, 6, 0)
    assert info.stopped_utc is not None
    rows = reader.rows(sid)
    assert [r.seq for r in rows] == list(range(10))
    assert rows[3] == _row(3, valid=False) and rows[4] == _row(4, valid=True)
    assert reader.integrity_ok()
    setup = reader.setup(sid)
    assert setup["wingspan_m"] == 8.5 and setup["camera"]["image_size_wh"] == [320, 180]


def test_row_from_keeps_no_nan(tmp_path: Path) -> None:
    out = TrackOutput(seq=1, t_s=1.0, valid=False, status=TrackStatus.SEARCHING)
    row = row_from(out, None, 0.0)
    assert row.valid == 0 and row.x_cam_m is None and row.lat_deg is None
    bad = dataclasses.replace(_out(2), protection_level_m=float("nan"))
    assert row_from(bad, None, 0.0).protection_level_m is None


def test_a_session_left_open_by_a_crash_is_closed_at_its_last_row(tmp_path: Path) -> None:
    db = tmp_path / "r.sqlite"
    rec = Recorder(db).__enter__()
    sid = rec.start_session("approach", "test", "{}")
    rec.record(_row(0))
    assert rec._con is not None
    rec._con.close()  # the process "dies": the session is never stopped
    with Recorder(db):
        pass
    info = RecordingReader(db).session(sid)
    assert info is not None and info.stopped_utc is not None
    assert info.stopped_utc.startswith("2023-11-14T22:13:20")  # t_unix_s of the last row


def test_exports_csv_geojson_kml(tmp_path: Path) -> None:
    db = tmp_path / "r.sqlite"
    with Recorder(db) as rec:
        sid = rec.start_session("approach", "test", "{}")
        for i in range(6):
            rec.record(_row(i, valid=i != 2))
        rec.record(row_from(TrackOutput(6, 2.0, False, TrackStatus.LOST), None, 0.0))
    reader = RecordingReader(db)
    info = reader.session(sid)
    assert info is not None
    rows = reader.rows(sid)

    table = list(csv.reader(io.StringIO(export_csv(rows))))
    assert tuple(table[0]) == ROW_COLUMNS and len(table) == 1 + 7
    assert table[-1][ROW_COLUMNS.index("lat_deg")] == ""

    gj = export_geojson(info, rows)
    line = gj["features"][0]["geometry"]
    assert line["type"] == "LineString" and len(line["coordinates"]) == 5
    lon, lat, _ = line["coordinates"][0]
    assert lon == pytest.approx(rows[0].lon_deg) and lat == pytest.approx(rows[0].lat_deg)
    assert len(gj["features"]) == 1 + 6  # a point per positioned row
    json.dumps(gj, allow_nan=False)

    root = ET.fromstring(export_kml(info, rows))
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    coords = root.find(".//k:LineString/k:coordinates", ns)
    assert coords is not None and coords.text is not None
    triples = [c.split(",") for c in coords.text.split()]
    assert len(triples) == 5
    assert float(triples[0][2]) == pytest.approx(rows[0].alt_msl_m, abs=0.01)


def test_session_policy_one_session_per_approach() -> None:
    pol = SessionPolicy(end_after_s=2.0)
    assert pol.decide(False, 0.0, False) is None
    assert pol.decide(True, 1.0, False) == "start"
    assert pol.decide(True, 2.0, True) is None
    assert pol.decide(False, 3.9, True) is None
    assert pol.decide(False, 4.1, True) == "stop"
    pol.manual = True
    assert pol.decide(False, 100.0, True) is None  # a manual session is closed by hand only


def test_frames_are_recorded_and_read_back(tmp_path: Path) -> None:
    db = tmp_path / "r.sqlite"
    rng = np.random.default_rng(3)
    frames = [
        Frame(rng.integers(0, 255, (180, 320, 3), dtype=np.uint8), 10.0 + i / 30.0, i)
        for i in range(25)
    ]
    with Recorder(db, record_frames=True, segment_s=0.3) as rec:
        sid = rec.start_session("approach", "test", "{}")
        for f in frames:
            rec.record_frame(f, 30.0)
    got = list(RecordingReader(db).frames(sid))
    assert [g.seq for g in got] == [f.seq for f in frames]
    assert [g.t_capture_s for g in got] == [f.t_capture_s for f in frames]
    assert all(g.image.shape == (180, 320, 3) for g in got)
    segs = sorted((tmp_path / "r.sqlite.frames" / f"{sid:06d}").glob("seg_*.avi"))
    assert len(segs) >= 3  # a new segment every 0.3 s of capture time


def test_reader_errors_name_the_problem(tmp_path: Path) -> None:
    assert RecordingReader(tmp_path / "none.sqlite").sessions() == []
    with pytest.raises(InputError, match="not found"):
        RecordingReader(tmp_path / "none.sqlite").rows(1)
    db = tmp_path / "r.sqlite"
    with Recorder(db) as rec:
        sid = rec.start_session("x", "y", "{}")
    with pytest.raises(InputError, match="no recorded frames"):
        list(RecordingReader(db).frames(sid))
    with pytest.raises(InputError, match="no session 99"):
        RecordingReader(db).setup(99)
    notdb = tmp_path / "not.sqlite"
    notdb.write_bytes(b"this is not a database" * 100)
    with pytest.raises(InputError, match="cannot"):
        Recorder(notdb).__enter__()


def _replay(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "service", "replay", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_replay_bad_inputs_exit_2(tmp_path: Path) -> None:
    db = tmp_path / "r.sqlite"
    with Recorder(db) as rec:
        sid = rec.start_session("x", "y", setup_json(STATION, CAM, BARE))
    p = _replay("7", "--recordings", str(db))
    assert p.returncode == 2 and "no session 7" in p.stderr
    p = _replay(str(sid), "--recordings", str(db))
    assert p.returncode == 2 and "no recorded frames" in p.stderr
    p = _replay("1", "--recordings", str(tmp_path / "missing.sqlite"))
    assert p.returncode == 2 and "not found" in p.stderr
    p = _replay("x")
    assert p.returncode == 2


def test_database_stays_readable_while_written(tmp_path: Path) -> None:
    """WAL: a reader sees every committed row while the writer keeps its connection."""
    db = tmp_path / "r.sqlite"
    with Recorder(db) as rec:
        sid = rec.start_session("x", "y", "{}")
        for i in range(5):
            rec.record(_row(i))
            con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
            n = con.execute("SELECT COUNT(*) FROM track WHERE session_id = ?", (sid,)).fetchone()
            con.close()
            assert n[0] == i + 1


def _pitched_station() -> Station:
    pose = STATION.camera_pose
    rot = rotation_enu_from_camera(53.0, 9.0, 1.5).tolist()
    return STATION.model_copy(
        update={"camera_pose": CameraPose(position=pose.position, rotation_enu_from_camera=rot)}
    )


def test_replay_rebuilds_the_chain_the_station_recorded(tmp_path: Path) -> None:
    """setup_json -> database -> chain_from_setup gives back the station's own chain: the
    surveyed vertical, the aircraft model and the sun (a bare ChainConfig has none of them)."""
    station = _pitched_station()
    live = dataclasses.replace(station_chain(8.5, station, 3.83, 0.9), sun_cam=(0.6, -0.48, 0.64))
    db = tmp_path / "r.sqlite"
    with Recorder(db) as rec:
        sid = rec.start_session("approach", "test", setup_json(station, CAM, live))
    doc = RecordingReader(db).setup(sid)
    chain, note = chain_from_setup(doc, station, 8.5, sid)
    assert note is None
    assert chain == live
    assert isinstance(chain.tracker, ApproachFilter)
    assert chain.tracker.up_cam == pytest.approx(tuple(camera_up(station.camera_pose)))
    assert chain != ChainConfig(wingspan_m=8.5)
    # The aircraft's flying speeds come back too.
    fast = with_speed_range(live, (20.0, 45.0))
    with Recorder(db) as rec:
        sid = rec.start_session("approach", "test", setup_json(station, CAM, fast))
    assert chain_from_setup(RecordingReader(db).setup(sid), station, 8.5, sid)[0] == fast
    # And a site's own allowance for an unmeasured crab (no fin arm).
    windy = station_chain(8.5, station, None, 0.0, unmeasured_crab_deg=25.0)
    assert windy.unmeasured_crab_rad == pytest.approx(math.radians(25.0))
    with Recorder(db) as rec:
        sid = rec.start_session("approach", "test", setup_json(station, CAM, windy))
    back = chain_from_setup(RecordingReader(db).setup(sid), station, 8.5, sid)[0]
    assert back.unmeasured_crab_rad == pytest.approx(windy.unmeasured_crab_rad)
    assert back == dataclasses.replace(windy, unmeasured_crab_rad=back.unmeasured_crab_rad)


def test_replay_of_an_old_or_malformed_chain_setup(tmp_path: Path) -> None:
    doc = json.loads(setup_json(STATION, CAM, BARE))
    old = {k: v for k, v in doc.items() if k != "chain"}
    chain, note = chain_from_setup(old, STATION, 8.5, 4)
    assert note is not None and "without the chain's aircraft model" in note
    assert chain.fin_arm_m is None and chain.tip_chord_m == 0.0 and chain.sun_cam is None
    for bad in ({"fin_arm_m": "x", "tip_chord_m": 0.0, "sun_cam": None},
                {"fin_arm_m": None, "tip_chord_m": 0.0, "sun_cam": [1.0, 2.0]},
                {"tip_chord_m": 0.0, "sun_cam": None},
                {**doc["chain"], "unmeasured_crab_deg": 90.0},
                {**doc["chain"], "unmeasured_crab_deg": "wide"}):  # fmt: skip
        with pytest.raises(InputError, match=r"recorded chain setup is malformed.*expected"):
            chain_from_setup({**doc, "chain": bad}, STATION, 8.5, 4)
    # A session recorded before the allowance was: today's default.
    before = {k: v for k, v in doc["chain"].items() if k != "unmeasured_crab_deg"}
    chain, _ = chain_from_setup({**doc, "chain": before}, STATION, 8.5, 4)
    assert chain.unmeasured_crab_rad == pytest.approx(math.radians(UNMEASURED_CRAB_DEG))
