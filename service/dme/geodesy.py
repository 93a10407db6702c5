"""WGS84 conversions for paper C, all through pymap3d (no hand-written ellipsoid code).

Positions: ECEF metres as (..., 3) arrays; geodetic as latitude/longitude degrees and
ellipsoid height metres; ENU metres about a geodetic origin.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pymap3d

FloatArray = npt.NDArray[np.float64]


def geodetic_to_ecef(
    lat_deg: npt.ArrayLike, lon_deg: npt.ArrayLike, h_m: npt.ArrayLike
) -> FloatArray:
    """Geodetic -> (..., 3) ECEF metres (pymap3d.geodetic2ecef)."""
    x, y, z = pymap3d.geodetic2ecef(np.asarray(lat_deg), np.asarray(lon_deg), np.asarray(h_m))
    return np.stack([np.asarray(x), np.asarray(y), np.asarray(z)], axis=-1).astype(np.float64)


def ecef_to_geodetic(ecef_m: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(..., 3) ECEF metres -> (lat_deg, lon_deg, h_m) arrays (pymap3d.ecef2geodetic)."""
    p = np.asarray(ecef_m, dtype=np.float64)
    lat, lon, h = pymap3d.ecef2geodetic(p[..., 0], p[..., 1], p[..., 2])
    return np.asarray(lat, np.float64), np.asarray(lon, np.float64), np.asarray(h, np.float64)


def ecef_to_enu(ecef_m: FloatArray, lat0_deg: float, lon0_deg: float, h0_m: float) -> FloatArray:
    """(..., 3) ECEF -> (..., 3) ENU metres about (lat0, lon0, h0) (pymap3d.ecef2enu)."""
    p = np.asarray(ecef_m, dtype=np.float64)
    e, n, u = pymap3d.ecef2enu(p[..., 0], p[..., 1], p[..., 2], lat0_deg, lon0_deg, h0_m)
    return np.stack([np.asarray(e), np.asarray(n), np.asarray(u)], axis=-1).astype(np.float64)


def enu_to_ecef(enu_m: FloatArray, lat0_deg: float, lon0_deg: float, h0_m: float) -> FloatArray:
    """(..., 3) ENU about (lat0, lon0, h0) -> (..., 3) ECEF metres (pymap3d.enu2ecef)."""
    p = np.asarray(enu_m, dtype=np.float64)
    x, y, z = pymap3d.enu2ecef(p[..., 0], p[..., 1], p[..., 2], lat0_deg, lon0_deg, h0_m)
    return np.stack([np.asarray(x), np.asarray(y), np.asarray(z)], axis=-1).astype(np.float64)


def rotation_enu_from_ecef(lat_deg: float, lon_deg: float) -> FloatArray:
    """(3, 3) rotation R with v_enu = R @ v_ecef at (lat, lon), built with pymap3d.ecef2enuv."""
    eye = np.eye(3)
    e, n, u = pymap3d.ecef2enuv(eye[:, 0], eye[:, 1], eye[:, 2], lat_deg, lon_deg)
    return np.vstack([np.asarray(e), np.asarray(n), np.asarray(u)]).astype(np.float64)


def up_ecef(lat_deg: float, lon_deg: float) -> FloatArray:
    """(3,) unit ellipsoid normal (local up) in ECEF at (lat, lon)."""
    return np.asarray(rotation_enu_from_ecef(lat_deg, lon_deg)[2], dtype=np.float64)
