"""Dilution of precision for range-only positioning, and relation (12) of paper C.

DME ranges carry no receiver clock term, so the geometry matrix has one row per range, the
unit line of sight in local East-North-Up, and three columns (or two for the
altitude-aided, horizontal-only solution).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from service.dme.errors import DegenerateGeometryError, InsufficientStationsError
from service.dme.geodesy import ecef_to_geodetic, rotation_enu_from_ecef

FloatArray = npt.NDArray[np.float64]

# Inverse condition number below which (H^T H) is treated as singular.
MIN_RCOND = 1e-10


@dataclass(frozen=True, slots=True)
class Dop:
    """hdop: sqrt(G_EE + G_NN); vdop: sqrt(G_UU) (nan for the horizontal-only solution)."""

    hdop: float
    vdop: float


def dop_from_los(los_enu: FloatArray, horizontal_only: bool = False) -> Dop:
    """DOP from (n, 3) unit LOS vectors in local ENU; G = (H^T H)^-1 with H = LOS rows."""
    los = np.asarray(los_enu, dtype=np.float64)
    h = los[:, :2] if horizontal_only else los
    k = h.shape[1]
    if h.shape[0] < k:
        raise InsufficientStationsError(f"need at least {k} ranges for DOP, got {h.shape[0]}")
    a = h.T @ h
    if 1.0 / np.linalg.cond(a) < MIN_RCOND:
        raise DegenerateGeometryError(
            f"geometry matrix is singular (rcond {1.0 / np.linalg.cond(a):.1e}): "
            "lines of sight do not span the unknowns"
        )
    g = np.linalg.inv(a)
    vdop = math.nan if horizontal_only else math.sqrt(g[2, 2])
    return Dop(hdop=math.sqrt(g[0, 0] + g[1, 1]), vdop=vdop)


def dop_at(
    pos_ecef_m: FloatArray, stations_ecef_m: FloatArray, horizontal_only: bool = False
) -> Dop:
    """DOP of the stations (n, 3) ECEF seen from the aircraft at (3,) ECEF."""
    lat, lon, _ = ecef_to_geodetic(np.asarray(pos_ecef_m))
    rot = rotation_enu_from_ecef(float(lat), float(lon))
    d = np.asarray(stations_ecef_m) - np.asarray(pos_ecef_m)[None, :]
    los = d / np.linalg.norm(d, axis=1)[:, None]
    return dop_from_los(los @ rot.T, horizontal_only=horizontal_only)


def horizontal_error_m(range_error_m: float, hdop: float) -> float:
    """Relation (12): horizontal position error = DME range error x HDOP (1-sigma / RMS)."""
    return range_error_m * hdop
