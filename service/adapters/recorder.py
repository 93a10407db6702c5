"""The recorder: every approach as one session in SQLite, exportable as CSV, GeoJSON and KML.

Durability: WAL journal with `synchronous=FULL`, one transaction per recorded row; a row counts
as recorded when `record()` has returned (its commit has reached the disk). A crash (SIGKILL,
power loss) loses at most the row being written, never a committed one, and never corrupts the
file (tests/integration/test_recorder_kill.py checks both, 50+ kills).

Optional frame recording writes the camera frames as MJPEG AVI segments beside the database
(`<db>.frames/<session>/seg_00001.avi`, a new segment every `segment_s`) with each frame's
capture time and sequence in the `frames` table, so `runway-tracker replay SESSION` can feed
them back through the chain with the original timestamps. Readers (the API) open their own
read-only connections; WAL lets them read while the worker writes.
"""

from __future__ import annotations

import csv
import io
import json
import logging
import math
import sqlite3
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import astuple, dataclass, fields
from datetime import UTC, datetime
from pathlib import Path
from types import TracebackType
from typing import Any, Self
from xml.sax.saxutils import escape

import cv2
import numpy as np
import numpy.typing as npt

from service.errors import InputError
from service.frame import Frame
from service.guidance.compute import Guidance
from service.tracking.output import TrackOutput

log = logging.getLogger(__name__)

SCHEMA_VERSION = 1
FRAME_FOURCC = "MJPG"


@dataclass(frozen=True, slots=True)
class TrackRow:
    """One recorded frame of a session (camera frame, runway frame, geodetic, accuracy)."""

    seq: int
    t_capture_s: float
    t_unix_s: float
    valid: int
    status: str
    range_m: float | None
    x_cam_m: float | None
    y_cam_m: float | None
    z_cam_m: float | None
    x_rwy_m: float | None
    y_rwy_m: float | None
    z_rwy_m: float | None
    lat_deg: float | None
    lon_deg: float | None
    alt_ellipsoid_m: float | None
    alt_msl_m: float | None
    vn_mps: float | None
    ve_mps: float | None
    vd_mps: float | None
    sigma_h_m: float | None
    sigma_v_m: float | None
    sigma_range_m: float | None
    protection_level_m: float | None
    cross_track_m: float | None
    glide_path_deviation_m: float | None
    span_px: float | None
    meas_range_m: float | None


ROW_COLUMNS: tuple[str, ...] = tuple(f.name for f in fields(TrackRow))
_REAL = {f.name for f in fields(TrackRow)} - {"seq", "valid", "status"}


def _f(x: object) -> float | None:
    """Finite float or None (SQLite and JSON hold no NaN)."""
    if x is None:
        return None
    v = float(x)  # type: ignore[arg-type]
    return v if math.isfinite(v) else None


def row_from(out: TrackOutput, guidance: Guidance | None, t_unix_s: float) -> TrackRow:
    """Flatten one TrackOutput (+ its Guidance) into a recorder row."""
    pos = out.pos_cam_m
    g = guidance
    m = out.measurement
    return TrackRow(
        seq=int(out.seq),
        t_capture_s=float(out.t_s),
        t_unix_s=float(t_unix_s),
        valid=int(bool(out.valid) and (g is None or g.valid)),
        status=str(out.status),
        range_m=_f(out.range_m),
        x_cam_m=None if pos is None else _f(pos[0]),
        y_cam_m=None if pos is None else _f(pos[1]),
        z_cam_m=None if pos is None else _f(pos[2]),
        x_rwy_m=None if g is None else _f(g.pos_rwy_m[0]),
        y_rwy_m=None if g is None else _f(g.pos_rwy_m[1]),
        z_rwy_m=None if g is None else _f(g.pos_rwy_m[2]),
        lat_deg=None if g is None else _f(g.lat_deg),
        lon_deg=None if g is None else _f(g.lon_deg),
        alt_ellipsoid_m=None if g is None else _f(g.alt_ellipsoid_m),
        alt_msl_m=None if g is None else _f(g.alt_msl_m),
        vn_mps=None if g is None else _f(g.vel_ned_mps[0]),
        ve_mps=None if g is None else _f(g.vel_ned_mps[1]),
        vd_mps=None if g is None else _f(g.vel_ned_mps[2]),
        sigma_h_m=None if g is None else _f(g.sigma_h_m),
        sigma_v_m=None if g is None else _f(g.sigma_v_m),
        sigma_range_m=None if g is None else _f(g.sigma_range_m),
        protection_level_m=_f(out.protection_level_m),
        cross_track_m=None if g is None else _f(g.cross_track_m),
        glide_path_deviation_m=None if g is None else _f(g.glide_path_deviation_m),
        span_px=None if m is None else _f(m.span_px),
        meas_range_m=None if out.fix is None or out.fix.bearing_only else _f(out.fix.range_m),
    )


@dataclass(frozen=True, slots=True)
class SessionInfo:
    id: int
    name: str
    reason: str
    started_utc: str
    stopped_utc: str | None
    rows: int
    valid_rows: int
    frames: int


def _utc_iso(t_unix_s: float) -> str:
    return datetime.fromtimestamp(t_unix_s, UTC).isoformat(timespec="milliseconds")


def _connect(path: Path, *, readonly: bool) -> sqlite3.Connection:
    if readonly:
        if not path.is_file():
            raise InputError(f"recording database not found: {path}")
        con = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=5.0)
    else:
        path.parent.mkdir(parents=True, exist_ok=True)
        # Opened by the lifespan, written by the worker thread: one user at a time.
        con = sqlite3.connect(path, timeout=5.0, isolation_level=None, check_same_thread=False)
        con.execute("PRAGMA journal_mode=WAL")
        con.execute("PRAGMA synchronous=FULL")
    con.execute("PRAGMA foreign_keys=ON")
    return con


def _create_schema(con: sqlite3.Connection) -> None:
    cols = ", ".join(f"{c} {'REAL' if c in _REAL else 'INTEGER'}" for c in ROW_COLUMNS)
    cols = cols.replace("status INTEGER", "status TEXT")
    con.executescript(
        f"""
        CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
        CREATE TABLE IF NOT EXISTS sessions (
            id INTEGER PRIMARY KEY AUTOINCREMENT,
            name TEXT NOT NULL, reason TEXT NOT NULL,
            started_utc TEXT NOT NULL, stopped_utc TEXT,
            setup_json TEXT NOT NULL, frames_dir TEXT);
        CREATE TABLE IF NOT EXISTS track (
            session_id INTEGER NOT NULL REFERENCES sessions(id), {cols},
            PRIMARY KEY (session_id, seq));
        CREATE TABLE IF NOT EXISTS frames (
            session_id INTEGER NOT NULL REFERENCES sessions(id), seq INTEGER NOT NULL,
            t_capture_s REAL NOT NULL, segment TEXT NOT NULL, idx INTEGER NOT NULL,
            PRIMARY KEY (session_id, seq));
        INSERT OR IGNORE INTO meta VALUES ('schema_version', '{SCHEMA_VERSION}');
        """
    )


class _SegmentWriter:
    """MJPEG AVI segments of one session; a crash loses at most the open segment's index."""

    def __init__(self, folder: Path, segment_s: float) -> None:
        self.folder = folder
        self.segment_s = segment_s
        self._writer: cv2.VideoWriter | None = None
        self._name = ""
        self._idx = 0
        self._count = 0
        self._t0 = 0.0

    def write(self, frame: Frame, fps: float) -> tuple[str, int]:
        img = frame.image
        if img.ndim == 2:
            img = np.asarray(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR), dtype=np.uint8)
        if self._writer is None or frame.t_capture_s - self._t0 >= self.segment_s:
            self.close()
            self._count += 1
            self._name = f"seg_{self._count:05d}.avi"
            h, w = img.shape[:2]
            self.folder.mkdir(parents=True, exist_ok=True)
            self._writer = cv2.VideoWriter(
                str(self.folder / self._name),
                cv2.VideoWriter.fourcc(*FRAME_FOURCC),
                max(1.0, fps),
                (w, h),
            )
            self._idx = 0
            self._t0 = frame.t_capture_s
        self._writer.write(img)
        self._idx += 1
        return self._name, self._idx - 1

    def close(self) -> None:
        if self._writer is not None:
            self._writer.release()
            self._writer = None


class Recorder:
    """Writes sessions; used by the station's one worker thread only.

    `record()` returns once the row is committed with synchronous=FULL.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        record_frames: bool = False,
        segment_s: float = 60.0,
        clock_unix: Callable[[], float] = time.time,
    ) -> None:
        self.path = Path(path)
        self.record_frames = record_frames
        self.segment_s = segment_s
        self._clock_unix = clock_unix
        self._con: sqlite3.Connection | None = None
        self._session: int | None = None
        self._segments: _SegmentWriter | None = None
        self.rows_committed = 0

    def __enter__(self) -> Self:
        try:
            self._con = _connect(self.path, readonly=False)
            _create_schema(self._con)
            # Sessions left open by a crash are closed at the time of their last row.
            self._con.execute(
                "UPDATE sessions SET stopped_utc = COALESCE((SELECT strftime("
                "'%Y-%m-%dT%H:%M:%f+00:00', MAX(t.t_unix_s), 'unixepoch') FROM track t "
                "WHERE t.session_id = sessions.id), started_utc) WHERE stopped_utc IS NULL"
            )
        except sqlite3.Error as exc:
            raise InputError(f"recording database {self.path} cannot be used: {exc}") from exc
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        if self._con is not None:
            self.stop_session()
            self._con.close()
            self._con = None

    @property
    def session_id(self) -> int | None:
        return self._session

    def pragmas(self) -> dict[str, Any]:
        """journal_mode and synchronous of the writing connection (WAL, 2 = FULL)."""
        con = self._db()
        return {
            "journal_mode": con.execute("PRAGMA journal_mode").fetchone()[0],
            "synchronous": con.execute("PRAGMA synchronous").fetchone()[0],
        }

    def _db(self) -> sqlite3.Connection:
        if self._con is None:
            raise RuntimeError("Recorder used outside its context manager")
        return self._con

    def start_session(self, name: str, reason: str, setup_json: str) -> int:
        """Open a new session (closing any open one); returns its id."""
        self.stop_session()
        con = self._db()
        cur = con.execute(
            "INSERT INTO sessions (name, reason, started_utc, setup_json) VALUES (?, ?, ?, ?)",
            (name, reason, _utc_iso(self._clock_unix()), setup_json),
        )
        sid = int(cur.lastrowid or 0)
        if self.record_frames:
            folder = self.path.with_name(self.path.name + ".frames") / f"{sid:06d}"
            con.execute("UPDATE sessions SET frames_dir = ? WHERE id = ?", (str(folder), sid))
            self._segments = _SegmentWriter(folder, self.segment_s)
        self._session = sid
        log.info("recording session %d (%s)", sid, reason)
        return sid

    def stop_session(self) -> None:
        if self._session is None:
            return
        if self._segments is not None:
            self._segments.close()
            self._segments = None
        self._db().execute(
            "UPDATE sessions SET stopped_utc = ? WHERE id = ?",
            (_utc_iso(self._clock_unix()), self._session),
        )
        log.info("session %d closed", self._session)
        self._session = None

    def record(self, row: TrackRow) -> bool:
        """Commit one row to the open session; False when no session is open."""
        if self._session is None:
            return False
        placeholders = ", ".join("?" * (len(ROW_COLUMNS) + 1))
        self._db().execute(
            f"INSERT OR REPLACE INTO track (session_id, {', '.join(ROW_COLUMNS)}) "
            f"VALUES ({placeholders})",
            (self._session, *astuple(row)),
        )
        self.rows_committed += 1
        return True

    def record_frame(self, frame: Frame, fps: float) -> None:
        if self._session is None or self._segments is None:
            return
        name, idx = self._segments.write(frame, fps)
        self._db().execute(
            "INSERT OR REPLACE INTO frames VALUES (?, ?, ?, ?, ?)",
            (self._session, frame.seq, frame.t_capture_s, name, idx),
        )


# -- reading and export (any thread; read-only connections) ---------------------------------


class RecordingReader:
    """Read-only access to a recording database (sessions, rows, frames, exports)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def _open(self) -> sqlite3.Connection:
        try:
            return _connect(self.path, readonly=True)
        except sqlite3.Error as exc:
            raise InputError(f"recording database {self.path} cannot be read: {exc}") from exc

    def sessions(self, limit: int = 1000) -> list[SessionInfo]:
        if not self.path.is_file():
            return []
        con = self._open()
        try:
            cur = con.execute(
                """SELECT s.id, s.name, s.reason, s.started_utc, s.stopped_utc,
                    (SELECT COUNT(*) FROM track t WHERE t.session_id = s.id),
                    (SELECT COUNT(*) FROM track t WHERE t.session_id = s.id AND t.valid = 1),
                    (SELECT COUNT(*) FROM frames f WHERE f.session_id = s.id)
                   FROM sessions s ORDER BY s.id DESC LIMIT ?""",
                (limit,),
            )
            return [SessionInfo(*r) for r in cur.fetchall()]
        except sqlite3.Error as exc:
            raise InputError(f"recording database {self.path} cannot be read: {exc}") from exc
        finally:
            con.close()

    def session(self, session_id: int) -> SessionInfo | None:
        for s in self.sessions(limit=1 << 30):
            if s.id == session_id:
                return s
        return None

    def setup(self, session_id: int) -> dict[str, Any]:
        """The session's setup (station, camera intrinsics, wingspan) as recorded."""
        con = self._open()
        try:
            row = con.execute(
                "SELECT setup_json FROM sessions WHERE id = ?", (session_id,)
            ).fetchone()
        finally:
            con.close()
        if row is None:
            raise InputError(f"no session {session_id} in {self.path}")
        doc = json.loads(row[0])
        if not isinstance(doc, dict):
            raise InputError(f"session {session_id} in {self.path} has no usable setup")
        return doc

    def rows(self, session_id: int) -> list[TrackRow]:
        con = self._open()
        try:
            cur = con.execute(
                f"SELECT {', '.join(ROW_COLUMNS)} FROM track WHERE session_id = ? ORDER BY seq",
                (session_id,),
            )
            return [TrackRow(*r) for r in cur.fetchall()]
        finally:
            con.close()

    def committed_seqs(self, session_id: int | None = None) -> set[tuple[int, int]]:
        con = self._open()
        try:
            q = "SELECT session_id, seq FROM track"
            args: Sequence[Any] = ()
            if session_id is not None:
                q += " WHERE session_id = ?"
                args = (session_id,)
            return {(int(a), int(b)) for a, b in con.execute(q, args).fetchall()}
        finally:
            con.close()

    def frames(self, session_id: int) -> Iterator[Frame]:
        """The recorded frames of a session, with their original capture times."""
        con = self._open()
        try:
            row = con.execute(
                "SELECT frames_dir FROM sessions WHERE id = ?", (session_id,)
            ).fetchone()
            if row is None:
                raise InputError(f"no session {session_id} in {self.path}")
            if row[0] is None:
                raise InputError(
                    f"session {session_id} has no recorded frames (recorder.record_frames was off)"
                )
            folder = Path(row[0])
            index = con.execute(
                "SELECT seq, t_capture_s, segment, idx FROM frames WHERE session_id = ? "
                "ORDER BY seq",
                (session_id,),
            ).fetchall()
        finally:
            con.close()
        cap: cv2.VideoCapture | None = None
        current = ""
        pos = 0
        try:
            for seq, t_s, segment, idx in index:
                if segment != current:
                    if cap is not None:
                        cap.release()
                    cap = cv2.VideoCapture(str(folder / segment))
                    current, pos = segment, 0
                assert cap is not None
                while pos <= idx:
                    ok, img = cap.read()
                    pos += 1
                    if not ok:
                        break
                if ok and pos - 1 == idx:
                    image: npt.NDArray[np.uint8] = np.asarray(img, dtype=np.uint8)
                    yield Frame(image=image, t_capture_s=float(t_s), seq=int(seq))
        finally:
            if cap is not None:
                cap.release()

    def integrity_ok(self) -> bool:
        con = self._open()
        try:
            return bool(con.execute("PRAGMA integrity_check").fetchone()[0] == "ok")
        finally:
            con.close()


def export_csv(rows: Sequence[TrackRow]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(ROW_COLUMNS)
    for r in rows:
        w.writerow("" if v is None else v for v in astuple(r))
    return buf.getvalue()


def _positioned(rows: Sequence[TrackRow]) -> list[TrackRow]:
    return [r for r in rows if r.lat_deg is not None and r.lon_deg is not None]


def export_geojson(info: SessionInfo, rows: Sequence[TrackRow]) -> dict[str, Any]:
    """RFC 7946: a LineString of the valid track ([lon, lat, ellipsoid height]) and a Point
    per positioned row with its time, validity and accuracy as properties."""
    pos = _positioned(rows)
    valid = [r for r in pos if r.valid]
    feats: list[dict[str, Any]] = [
        {
            "type": "Feature",
            "geometry": {
                "type": "LineString",
                "coordinates": [[r.lon_deg, r.lat_deg, r.alt_ellipsoid_m] for r in valid],
            },
            "properties": {"session": info.id, "name": info.name, "kind": "valid track"},
        }
    ]
    for r in pos:
        feats.append(
            {
                "type": "Feature",
                "geometry": {
                    "type": "Point",
                    "coordinates": [r.lon_deg, r.lat_deg, r.alt_ellipsoid_m],
                },
                "properties": {
                    "seq": r.seq,
                    "time_utc": _utc_iso(r.t_unix_s),
                    "valid": bool(r.valid),
                    "status": r.status,
                    "range_m": r.range_m,
                    "sigma_h_m": r.sigma_h_m,
                    "sigma_v_m": r.sigma_v_m,
                    "protection_level_m": r.protection_level_m,
                },
            }
        )
    return {"type": "FeatureCollection", "features": feats}


def export_kml(info: SessionInfo, rows: Sequence[TrackRow]) -> str:
    """KML 2.2: the valid track as an absolute-altitude LineString (MSL, as KML wants)."""
    valid = [r for r in _positioned(rows) if r.valid and r.alt_msl_m is not None]
    coords = " ".join(f"{r.lon_deg:.8f},{r.lat_deg:.8f},{r.alt_msl_m:.2f}" for r in valid)
    name = escape(f"session {info.id}: {info.name}")
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<kml xmlns="http://www.opengis.net/kml/2.2"><Document>'
        f"<name>{name}</name>"
        '<Style id="track"><LineStyle><color>ff0000ff</color><width>3</width></LineStyle>'
        "</Style>"
        f"<Placemark><name>{name}</name><description>{len(valid)} valid points, started "
        f"{escape(info.started_utc)}</description><styleUrl>#track</styleUrl>"
        "<LineString><altitudeMode>absolute</altitudeMode>"
        f"<coordinates>{coords}</coordinates></LineString></Placemark>"
        "</Document></kml>\n"
    )


def export_json_text(doc: dict[str, Any]) -> str:
    return json.dumps(doc, separators=(",", ":"))


class SessionPolicy:
    """One session per approach: open when a track is confirmed, close after end_after_s
    without one. A manually started session is closed only manually."""

    def __init__(self, end_after_s: float) -> None:
        self.end_after_s = end_after_s
        self.manual = False
        self._last_track_s: float | None = None

    def decide(self, has_track: bool, t_s: float, session_open: bool) -> str | None:
        """'start', 'stop' or None for this frame."""
        if has_track:
            self._last_track_s = t_s
        if self.manual:
            return None
        if has_track and not session_open:
            return "start"
        if (
            session_open
            and self._last_track_s is not None
            and t_s - self._last_track_s > self.end_after_s
        ):
            return "stop"
        return None
