"""The paper's Table 1 trajectory and the chosen station layouts."""

import numpy as np
import pytest

from service.dme.errors import InsufficientStationsError
from service.dme.geodesy import ecef_to_enu, ecef_to_geodetic
from service.dme.layouts import LAYOUTS, layout_stations
from service.dme.trajectory import PaperTrajectory
from service.errors import InputError


def test_trajectory_matches_table_1() -> None:
    tr = PaperTrajectory.build()
    lat, lon, h = ecef_to_geodetic(tr.position_ecef_m(np.array([0.0, 362.0])))
    np.testing.assert_allclose(lat, [36.0, 36.5], atol=1e-9)
    np.testing.assert_allclose(lon, [127.0, 127.5], atol=1e-9)
    np.testing.assert_allclose(h, [100.0, 100.0], atol=1e-6)
    cruise_t = np.arange(100.0, 266.0, 5.0)
    np.testing.assert_allclose(tr.height_m(cruise_t), 10_000.0)
    speed = np.linalg.norm(tr.velocity_ecef_m_s(cruise_t), axis=1)
    np.testing.assert_allclose(speed, 238.0, rtol=0.002)
    assert tr.height_m(50.0) == pytest.approx(5050.0)  # half-way up at mid-climb


def test_trajectory_heads_north_east() -> None:
    tr = PaperTrajectory.build()
    end = ecef_to_enu(tr.position_ecef_m(362.0), 36.0, 127.0, 100.0)
    assert end[0] > 40e3
    assert end[1] > 50e3


def test_one_side_layout_is_left_of_the_route() -> None:
    tr = PaperTrajectory.build()
    mid = tr.position_ecef_m(181.0)
    lat, lon, h = ecef_to_geodetic(mid)
    v = ecef_to_enu(tr.position_ecef_m(182.0), float(lat), float(lon), float(h))[:2]
    for s in LAYOUTS["one_side"]:
        d = ecef_to_enu(s.ecef_m(), float(lat), float(lon), float(h))[:2]
        assert v[0] * d[1] - v[1] * d[0] > 0  # cross product > 0: left of the track


def test_subsets_are_nested() -> None:
    assert layout_stations("ring", 3) == LAYOUTS["ring"][:3]


@pytest.mark.parametrize(
    ("name", "n", "exc", "msg"),
    [
        ("nope", 5, InputError, "unknown layout 'nope'"),
        ("ring", 2, InsufficientStationsError, "3..5"),
        ("ring", 6, InputError, "3..5"),
    ],
    ids=["unknown", "too-few", "too-many"],
)
def test_bad_layout_requests(name: str, n: int, exc: type[Exception], msg: str) -> None:
    with pytest.raises(exc, match=msg):
        layout_stations(name, n)
