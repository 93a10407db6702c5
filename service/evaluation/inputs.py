"""Read the inputs of `runway-tracker evaluate`: the track CSV and the truth.

Track CSV (from `runway-tracker track`): columns frame, time_s, valid, range_m, x_m, y_m, z_m
(more are ignored). Empty cells or NaN where there is no position.

Truth, by content:
- truth CSV: at least frame, time_s, x_m, y_m, z_m, range_m, visible (camera frame);
- GPS CSV: time_s (receiver clock) and lat_deg, lon_deg and height_m (ellipsoid) or
  alt_msl_m (MSL; ellipsoid = MSL + the station's geoid separation);
- MAVLink .tlog: GLOBAL_POSITION_INT (time_boot_ms, lat/lon in 1e-7 deg, alt MSL in mm).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
from pymavlink import mavutil

from service.errors import InputError

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

TRACK_COLUMNS = ("frame", "time_s", "valid", "range_m", "x_m", "y_m", "z_m")
MEAS_COLUMNS = ("meas_x_m", "meas_y_m", "meas_z_m", "meas_range_m")
PL_COLUMN = "protection_level_m"  # optional: scored as integrity when present
SIGMA_RANGE_COLUMN = "sigma_track_range_m"  # optional: the 2-sigma coverage when present
TRUTH_COLUMNS = ("frame", "time_s", "x_m", "y_m", "z_m", "range_m", "visible")
GPS_COLUMNS = ("time_s", "lat_deg", "lon_deg")
TRUE_WORDS = {"1", "true", "yes", "y", "t"}


@dataclass(frozen=True, slots=True)
class Track:
    """frame: (N,) int. t_s: (N,). valid: (N,). pos_m: (N, 3) NaN where none. range_m: (N,).
    protection_level_m: (N,) NaN where none; None when the CSV has no protection_level_m
    column (it is optional: the integrity columns of `track`'s CSV). sigma_range_m: (N,)
    the track's reported range 1-sigma, NaN where none; None without its column."""

    frame: IntArray
    t_s: FloatArray
    valid: BoolArray
    pos_m: FloatArray
    range_m: FloatArray
    protection_level_m: FloatArray | None = None
    sigma_range_m: FloatArray | None = None


@dataclass(frozen=True, slots=True)
class FrameTruth:
    """Per-frame camera-frame truth. frame: (N,). t_s: (N,). pos_m: (N, 3). range_m: (N,).
    visible: (N,)."""

    frame: IntArray
    t_s: FloatArray
    pos_m: FloatArray
    range_m: FloatArray
    visible: BoolArray


@dataclass(frozen=True, slots=True)
class GpsTruth:
    """t_s: (N,) receiver clock, increasing. lla: (N, 3) lat_deg, lon_deg, ellipsoid height m
    (NaN height with msl set means: MSL given, geoid separation still to add)."""

    t_s: FloatArray
    lla: FloatArray
    height_is_msl: bool


def _read_csv(path: Path, what: str) -> tuple[list[str], list[dict[str, str]]]:
    if not path.is_file():
        raise InputError(f"{what} file not found: {path}")
    try:
        with path.open(encoding="utf-8", newline="") as fh:
            rd = csv.DictReader(fh)
            rows = list(rd)
            cols = [c.strip() for c in (rd.fieldnames or [])]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"{what} file {path} is not a readable CSV: {exc}") from exc
    rows = [{(k or "").strip(): (v or "").strip() for k, v in r.items()} for r in rows]
    return cols, rows


def _require(cols: list[str], need: tuple[str, ...], path: Path, what: str) -> None:
    missing = [c for c in need if c not in cols]
    if missing:
        raise InputError(
            f"{what} {path} is missing column(s) {', '.join(missing)}: expected at least "
            f"{','.join(need)}; found {','.join(cols) or 'no header'}"
        )


def _num(v: str, path: Path, col: str, line: int) -> float:
    if v == "" or v.lower() in {"nan", "none", "null"}:
        return math.nan
    try:
        return float(v)
    except ValueError as exc:
        raise InputError(f"{path} line {line}: column {col} is not a number: {v!r}") from exc


def _int(v: str, path: Path, col: str, line: int) -> int:
    x = _num(v, path, col, line)
    if not math.isfinite(x) or x != int(x):
        raise InputError(f"{path} line {line}: column {col} must be an integer, got {v!r}")
    return int(x)


def _flag(v: str) -> bool:
    return v.strip().lower() in TRUE_WORDS


def load_track(path: Path, measurements: bool = False) -> Track:
    """The track's filtered positions (valid rows only), or with `measurements` the raw
    per-frame measurements (columns meas_x_m, meas_y_m, meas_z_m, meas_range_m; a row counts
    when all three are present, whatever `valid` says)."""
    cols, rows = _read_csv(path, "track CSV")
    need = TRACK_COLUMNS + (MEAS_COLUMNS if measurements else ())
    _require(cols, need, path, "track CSV")
    if not rows:
        raise InputError(f"track CSV {path} has no rows")
    px = "meas_" if measurements else ""
    n = len(rows)
    frame = np.empty(n, np.int64)
    t = np.empty(n)
    valid = np.empty(n, bool)
    pos = np.empty((n, 3))
    rng = np.empty(n)
    has_pl = not measurements and PL_COLUMN in cols
    pl = np.full(n, np.nan)
    has_sigma = not measurements and SIGMA_RANGE_COLUMN in cols
    sigma = np.full(n, np.nan)
    for i, r in enumerate(rows):
        line = i + 2
        frame[i] = _int(r["frame"], path, "frame", line)
        t[i] = _num(r["time_s"], path, "time_s", line)
        pos[i] = [_num(r[px + c], path, px + c, line) for c in ("x_m", "y_m", "z_m")]
        rng[i] = _num(r[px + "range_m"], path, px + "range_m", line)
        finite = bool(np.all(np.isfinite(pos[i])))
        valid[i] = finite if measurements else (_flag(r["valid"]) and finite)
        if has_pl:
            pl[i] = _num(r[PL_COLUMN], path, PL_COLUMN, line)
        if has_sigma:
            sigma[i] = _num(r[SIGMA_RANGE_COLUMN], path, SIGMA_RANGE_COLUMN, line)
    if not np.all(np.isfinite(t)):
        raise InputError(f"track CSV {path}: every row needs a time_s")
    # a missing range cell falls back to the norm of the position
    rng = np.where(np.isfinite(rng), rng, np.linalg.norm(pos, axis=1))
    return Track(frame, t, valid, pos, rng, pl if has_pl else None,
                 sigma if has_sigma else None)  # fmt: skip


def load_truth_csv(path: Path, cols: list[str], rows: list[dict[str, str]]) -> FrameTruth:
    _require(cols, TRUTH_COLUMNS, path, "truth CSV")
    if not rows:
        raise InputError(f"truth CSV {path} has no rows")
    n = len(rows)
    frame = np.empty(n, np.int64)
    t = np.empty(n)
    pos = np.empty((n, 3))
    rng = np.empty(n)
    vis = np.empty(n, bool)
    for i, r in enumerate(rows):
        line = i + 2
        frame[i] = _int(r["frame"], path, "frame", line)
        t[i] = _num(r["time_s"], path, "time_s", line)
        pos[i] = [_num(r[c], path, c, line) for c in ("x_m", "y_m", "z_m")]
        rng[i] = _num(r["range_m"], path, "range_m", line)
        vis[i] = _flag(r["visible"]) and bool(np.all(np.isfinite(pos[i])))
    return FrameTruth(frame, t, pos, rng, vis)


def load_gps_csv(path: Path, cols: list[str], rows: list[dict[str, str]]) -> GpsTruth:
    _require(cols, GPS_COLUMNS, path, "GPS CSV")
    if "height_m" in cols:
        hcol, msl = "height_m", False
    elif "alt_msl_m" in cols:
        hcol, msl = "alt_msl_m", True
    else:
        raise InputError(
            f"GPS CSV {path} needs a height column: height_m (ellipsoid) or alt_msl_m (MSL)"
        )
    data = np.array(
        [
            [_num(r[c], path, c, i + 2) for c in ("time_s", "lat_deg", "lon_deg", hcol)]
            for i, r in enumerate(rows)
        ]
    ).reshape(-1, 4)
    data = data[np.all(np.isfinite(data), axis=1)]
    return _gps(data, path, msl)


def _gps(data: FloatArray, path: Path, msl: bool) -> GpsTruth:
    if len(data) < 2:
        raise InputError(f"GPS truth {path} has {len(data)} usable position fixes, need >= 2")
    order = np.argsort(data[:, 0], kind="stable")
    data = data[order]
    keep = np.concatenate([[True], np.diff(data[:, 0]) > 0])  # drop repeated timestamps
    data = data[keep]
    return GpsTruth(data[:, 0].copy(), data[:, 1:4].copy(), msl)


def load_tlog(path: Path) -> GpsTruth:
    """GLOBAL_POSITION_INT from a MAVLink telemetry log; time = time_boot_ms / 1000."""
    if not path.is_file():
        raise InputError(f"tlog file not found: {path}")
    try:
        mlog = mavutil.mavlink_connection(str(path), dialect="common")
    except Exception as exc:  # pymavlink raises assorted types for unreadable files
        raise InputError(f"cannot read {path} as a MAVLink tlog: {exc}") from exc
    fixes: list[tuple[float, float, float, float]] = []
    try:
        while True:
            msg = mlog.recv_match(type="GLOBAL_POSITION_INT")
            if msg is None:
                break
            if msg.lat == 0 and msg.lon == 0:  # no fix yet
                continue
            fixes.append((msg.time_boot_ms / 1000.0, msg.lat / 1e7, msg.lon / 1e7,
                          msg.alt / 1000.0))  # fmt: skip
    finally:
        mlog.close()
    if not fixes:
        raise InputError(
            f"tlog {path} has no GLOBAL_POSITION_INT position messages: nothing to compare with"
        )
    return _gps(np.asarray(fixes, dtype=np.float64), path, msl=True)


def load_truth(path: Path) -> FrameTruth | GpsTruth:
    """Dispatch on content: a .tlog, a per-frame truth CSV, or a GPS CSV."""
    if path.suffix.lower() == ".tlog":
        return load_tlog(path)
    cols, rows = _read_csv(path, "truth")
    if "frame" in cols and "x_m" in cols:
        return load_truth_csv(path, cols, rows)
    if "lat_deg" in cols:
        return load_gps_csv(path, cols, rows)
    raise InputError(
        f"truth {path} is neither a truth CSV (frame,time_s,x_m,y_m,z_m,range_m,visible), "
        "a GPS CSV (time_s,lat_deg,lon_deg,height_m|alt_msl_m) nor a .tlog; "
        f"found columns {','.join(cols) or 'none'}"
    )
