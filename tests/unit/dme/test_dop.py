"""HDOP/VDOP for range-only geometry and relation (12)."""

import math

import numpy as np
import pytest

from service.dme.dop import dop_at, dop_from_los, horizontal_error_m
from service.dme.errors import DegenerateGeometryError, InsufficientStationsError
from service.dme.geodesy import geodetic_to_ecef
from tests.unit.dme.scene import enu_stations


def test_four_stations_on_the_horizon_give_hdop_one() -> None:
    los = np.array([[1.0, 0, 0], [0, 1.0, 0], [-1.0, 0, 0], [0, -1.0, 0]])
    assert dop_from_los(los, horizontal_only=True).hdop == pytest.approx(1.0)
    assert math.isnan(dop_from_los(los, horizontal_only=True).vdop)


def test_3d_dop_of_a_symmetric_cone() -> None:
    el = math.radians(30.0)
    los = np.array(
        [
            [math.cos(el) * math.sin(a), math.cos(el) * math.cos(a), math.sin(el)]
            for a in np.radians([0, 90, 180, 270])
        ]
    )
    # H^T H = diag(2 cos^2, 2 cos^2, 4 sin^2)
    d = dop_from_los(los)
    assert d.hdop == pytest.approx(math.sqrt(2 / (2 * math.cos(el) ** 2)))
    assert d.vdop == pytest.approx(math.sqrt(1 / (4 * math.sin(el) ** 2)))


def test_distant_ground_stations_give_large_vdop_small_hdop() -> None:
    stations = enu_stations([(0, 140), (130, 40), (80, -115), (-85, -110), (-135, 30)])
    d = dop_at(geodetic_to_ecef(36.25, 127.25, 10_000.0), stations)
    assert d.hdop < 1.0
    assert d.vdop > 4.0


def test_singular_and_short_geometry_raise() -> None:
    with pytest.raises(DegenerateGeometryError, match="singular"):
        dop_from_los(np.array([[1.0, 0, 0], [-1.0, 0, 0], [1.0, 0, 0]]), horizontal_only=True)
    with pytest.raises(InsufficientStationsError, match="at least 3"):
        dop_from_los(np.array([[1.0, 0, 0], [0, 1.0, 0]]))


def test_relation_12() -> None:
    assert horizontal_error_m(30.0, 0.9) == pytest.approx(27.0)
