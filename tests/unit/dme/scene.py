"""Constellations for the paper-C unit tests (built in code, no files)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from service.dme.geodesy import enu_to_ecef

FloatArray = npt.NDArray[np.float64]
ORIGIN = (36.25, 127.25, 0.0)


def enu_stations(coords_km: list[tuple[float, float]], height_m: float = 50.0) -> FloatArray:
    """(n, 3) ECEF stations from East/North kilometres about ORIGIN."""
    enu = np.array([[e * 1e3, n * 1e3, height_m] for e, n in coords_km])
    return enu_to_ecef(enu, *ORIGIN)
