"""The sun's direction (service.geometry.sun): astral's solar position against a published
value, ENU from azimuth / elevation, the camera frame through the surveyed pose (as the bench
and the renderer light the simulator), and no sun below the horizon."""

from __future__ import annotations

import datetime as dt
import importlib.util
import math
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from calibration.station import CameraPose, GeodeticPoint, rotation_enu_from_camera
from service.geometry.sun import (
    solar_az_el_deg,
    sun_at,
    sun_direction,
    sun_enu,
    sun_in_camera,
)
from service.sim.render import Renderer
from service.sim.scenario import make_scenario
from service.sim.site import build_station

ROOT = Path(__file__).resolve().parents[3]


def _angle_deg(a: float, b: float) -> float:
    """Smallest difference of two azimuths, degrees."""
    return abs((a - b + 180.0) % 360.0 - 180.0)


def test_solar_position_matches_the_nrel_spa_published_example() -> None:
    # Reda & Andreas, "Solar Position Algorithm for Solar Radiation Applications", NREL
    # report TP-560-34302 (2003, rev. 2008), Table A5.1 / Solar Energy 76(5) 2004: Golden,
    # Colorado, lat 39.742476, lon -105.1786, 1830.14 m, 17 October 2003 12:30:30 local time
    # (UTC-7): topocentric zenith 50.11162 deg (refraction at 820 mbar, 11 C), azimuth
    # 194.34024 deg (eastward from north).
    site = GeodeticPoint(lat_deg=39.742476, lon_deg=-105.1786, height_m=1830.14)
    when = dt.datetime(2003, 10, 17, 12, 30, 30, tzinfo=dt.timezone(dt.timedelta(hours=-7)))
    az, el = solar_az_el_deg(site, when)
    assert _angle_deg(az, 194.34024) < 0.5
    assert abs((90.0 - el) - 50.11162) < 0.5


def test_the_same_instant_in_utc_gives_the_same_sun() -> None:
    site = GeodeticPoint(lat_deg=39.742476, lon_deg=-105.1786, height_m=1830.14)
    local = dt.datetime(2003, 10, 17, 12, 30, 30, tzinfo=dt.timezone(dt.timedelta(hours=-7)))
    utc = dt.datetime(2003, 10, 17, 19, 30, 30, tzinfo=dt.UTC)
    assert solar_az_el_deg(site, local) == pytest.approx(solar_az_el_deg(site, utc), abs=1e-9)


def test_southern_summer_noon_sun_is_north_at_90_minus_lat_plus_declination() -> None:
    # 40 deg S on the December solstice near solar noon at Greenwich (the equation of time is
    # +1.7 min): the sun stands 90 - 40 + 23.44 = 73.44 deg up, due north.
    site = GeodeticPoint(lat_deg=-40.0, lon_deg=0.0, height_m=0.0)
    az, el = solar_az_el_deg(site, dt.datetime(2026, 12, 21, 11, 58, tzinfo=dt.UTC))
    assert abs(el - 73.44) < 0.5
    assert _angle_deg(az, 0.0) < 3.0


def test_naive_time_is_refused() -> None:
    site = GeodeticPoint(lat_deg=0.0, lon_deg=0.0, height_m=0.0)
    with pytest.raises(ValueError, match="timezone-aware"):
        solar_az_el_deg(site, dt.datetime(2026, 1, 1, 12, 0))


@pytest.mark.parametrize(
    ("az", "el", "enu"),
    [
        (0.0, 0.0, (0.0, 1.0, 0.0)),
        (90.0, 0.0, (1.0, 0.0, 0.0)),
        (180.0, 30.0, (0.0, -math.cos(math.radians(30)), 0.5)),
        (270.0, 45.0, (-math.sqrt(0.5), 0.0, math.sqrt(0.5))),
        (123.0, 90.0, (0.0, 0.0, 1.0)),
    ],
    ids=["north", "east", "south-30", "west-45", "zenith"],
)
def test_sun_enu_from_azimuth_and_elevation(
    az: float, el: float, enu: tuple[float, float, float]
) -> None:
    v = sun_enu(az, el)
    assert v == pytest.approx(np.array(enu), abs=1e-12)
    assert float(np.linalg.norm(v)) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("bad", [(0.0, 91.0), (math.nan, 10.0), (10.0, math.inf)])
def test_sun_enu_refuses_impossible_angles(bad: tuple[float, float]) -> None:
    with pytest.raises(ValueError, match="sun"):
        sun_enu(*bad)


def _pose(az: float, el: float, roll: float) -> CameraPose:
    return CameraPose(
        position=GeodeticPoint(lat_deg=35.0, lon_deg=127.0, height_m=50.0),
        rotation_enu_from_camera=rotation_enu_from_camera(az, el, roll).tolist(),
    )


def test_sun_behind_the_camera_and_to_its_right() -> None:
    # Camera looks north, level: the sun due south on the horizon is straight behind it
    # (-z); due east is to the image's right (+x); the zenith is up (-y).
    pose = _pose(0.0, 0.0, 0.0)
    assert sun_in_camera(pose, 180.0, 1e-9) == pytest.approx((0.0, 0.0, -1.0), abs=1e-6)
    assert sun_in_camera(pose, 90.0, 1e-9) == pytest.approx((1.0, 0.0, 0.0), abs=1e-6)
    assert sun_in_camera(pose, 0.0, 90.0) == pytest.approx((0.0, -1.0, 0.0), abs=1e-12)


@pytest.mark.parametrize("el", [0.0, -0.5, -30.0, -90.0], ids=["horizon", "-0.5", "-30", "nadir"])
def test_no_sun_on_or_below_the_horizon(el: float) -> None:
    pose = _pose(250.0, 3.0, 0.0)
    assert sun_in_camera(pose, 135.0, el) is None
    d = sun_direction(pose, 135.0, el)
    assert d.sun_cam is None and d.elevation_deg == el


def test_sun_at_night_is_none() -> None:
    # 35 N 127 E at 00:00 local (15:00 UTC) in June: the sun is far below the horizon.
    pose = _pose(250.0, 3.0, 0.0)
    d = sun_at(pose, dt.datetime(2026, 6, 21, 15, 0, tzinfo=dt.UTC))
    assert d.elevation_deg < -20.0 and d.sun_cam is None


def _bench_tracking() -> ModuleType:
    path = ROOT / "bench" / "bench_tracking.py"
    spec = importlib.util.spec_from_file_location("bench_tracking_for_sun_test", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look the module up while it loads
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize(
    ("name", "over"),
    [("approach", {}), ("crab", {"crab_deg": 20.0}), ("departure", {}), ("low-contrast", {})],
    ids=["approach", "crab20", "departure", "low-contrast"],
)
def test_camera_frame_sun_matches_the_bench_and_the_renderer(
    name: str, over: dict[str, float]
) -> None:
    sc = make_scenario(name, seed=1, **over)
    lt = sc.lighting
    got = sun_direction(
        build_station(sc).camera_pose, lt.sun_azimuth_deg, lt.sun_elevation_deg
    ).sun_cam
    assert got is not None
    # what bench_tracking gives the chain (ENU about the camera)
    want = _bench_tracking()._sun_cam(sc)
    assert got == pytest.approx(want, abs=1e-12)
    # what the renderer lights the aircraft with (ENU at the threshold, a few hundred metres
    # away: the two tangent planes differ by thousandths of a degree)
    lit = np.asarray(Renderer(sc)._sun_cam, dtype=np.float64)
    cos = float(np.asarray(got) @ lit)
    assert math.degrees(math.acos(min(cos, 1.0))) < 0.05
