"""Ground-station layouts for the paper-C simulation (chosen here: the paper gives none).

Each layout lists five stations; a run with N stations uses the first N, so the 4- and
3-station sets are nested subsets (removing a station can only worsen the geometry).
Positions are WGS84 degrees and ellipsoid height, rounded to 0.01 deg; they were placed by
bearing and distance from the route's midpoint (36.25 N, 127.25 E). They are not surveyed
DME sites.

- ring: five stations 135-150 km around the route, the aircraft always inside (the paper's
  Fig. 5 situation: HDOP < 1, cruise VDOP about 6).
- near: the same bearings at 40-50 km.
- wide: a ring at 180-210 km.
- half: stations mostly east of the route (3-station subset spans about 110 deg).
- one_side: all stations north-west of the route, i.e. on the aircraft's left (the paper's
  "layout 3", every station on one side). Ordered so that the 3-station subset is the
  narrowest cluster (its HDOP about 4.4).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from service.dme.errors import InsufficientStationsError
from service.dme.geodesy import geodetic_to_ecef
from service.errors import InputError

FloatArray = npt.NDArray[np.float64]

STATION_HEIGHT_M = 50.0


@dataclass(frozen=True, slots=True)
class GroundStation:
    name: str
    lat_deg: float
    lon_deg: float
    height_m: float = STATION_HEIGHT_M

    def ecef_m(self) -> FloatArray:
        return geodetic_to_ecef(self.lat_deg, self.lon_deg, self.height_m)


def _stations(prefix: str, coords: list[tuple[float, float]]) -> tuple[GroundStation, ...]:
    return tuple(GroundStation(f"{prefix}{i + 1}", la, lo) for i, (la, lo) in enumerate(coords))


LAYOUTS: dict[str, tuple[GroundStation, ...]] = {
    "ring": _stations(
        "R", [(37.54, 127.53), (35.15, 128.02), (36.12, 125.59), (36.45, 128.73), (35.12, 126.45)]
    ),
    "near": _stations(
        "N", [(36.65, 127.34), (35.90, 127.50), (36.21, 126.70), (36.31, 127.69), (35.90, 127.00)]
    ),
    "wide": _stations(
        "W", [(37.94, 128.03), (34.93, 128.59), (35.90, 124.96), (36.23, 129.25), (34.55, 126.51)]
    ),
    "half": _stations(
        "H", [(36.78, 128.41), (35.18, 127.48), (35.84, 128.11), (37.52, 127.83), (35.28, 126.26)]
    ),
    "one_side": _stations(
        "L", [(37.55, 126.48), (37.38, 126.87), (36.99, 126.61), (37.01, 126.30), (36.87, 125.89)]
    ),
}

MIN_STATIONS = 3  # a horizontal fix from fewer ground stations is ambiguous or underdetermined


def layout_stations(name: str, n_stations: int) -> tuple[GroundStation, ...]:
    """The first n_stations of layout `name`. Raises InputError for unknown names/counts."""
    if name not in LAYOUTS:
        raise InputError(f"unknown layout {name!r}; expected one of {', '.join(sorted(LAYOUTS))}")
    full = LAYOUTS[name]
    if not MIN_STATIONS <= n_stations <= len(full):
        if n_stations < MIN_STATIONS:
            raise InsufficientStationsError(
                f"--stations must be {MIN_STATIONS}..{len(full)} for layout {name!r}, "
                f"got {n_stations}"
            )
        raise InputError(
            f"--stations must be {MIN_STATIONS}..{len(full)} for layout {name!r}, got {n_stations}"
        )
    return full[:n_stations]
