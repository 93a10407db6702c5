from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from calibration.station import camera_to_geodetic
from service.guidance.compute import guidance_from_track
from service.tracking.output import TrackOutput, TrackStatus

from ._scene import make_station, on_glide_path, track_at

STATION = make_station()
DESCENT = np.tan(np.radians(3.0)) * 60.0


def test_round_trip_runway_frame_and_deviations() -> None:
    pos = on_glide_path(STATION, 1200.0, offset_right_m=7.0) + np.array([0.0, 0.0, 4.0])
    g = guidance_from_track(track_at(STATION, pos, np.array([60.0, 0.0, -DESCENT]), 5.0), STATION)
    assert g is not None and g.valid
    np.testing.assert_allclose(g.pos_rwy_m, pos, atol=1e-6)
    assert g.cross_track_m == pytest.approx(7.0, abs=1e-6)
    assert g.glide_path_deviation_m == pytest.approx(4.0, abs=1e-6)
    assert g.distance_to_threshold_m == pytest.approx(1200.0, abs=1e-6)
    assert g.height_above_threshold_m == pytest.approx(pos[2], abs=1e-6)
    # 4 m above the path at ~1486 m from the intercept point: atan(4/1486) ~ 0.154 deg
    gpip = STATION.runway.threshold_crossing_height_m / np.tan(np.radians(3.0))
    expected_deg = math.degrees(math.atan2(pos[2], 1200.0 + gpip)) - 3.0
    assert g.glide_path_deviation_deg == pytest.approx(expected_deg, abs=1e-9)
    assert g.time_to_threshold_s == pytest.approx(20.0, rel=1e-6)
    assert g.t_capture_s == 5.0 and g.seq == 0


def test_geodetic_msl_and_ned_velocity() -> None:
    pos = on_glide_path(STATION, 800.0)
    out = track_at(STATION, pos, np.array([60.0, 0.0, -DESCENT]), 1.0)
    g = guidance_from_track(out, STATION)
    assert g is not None
    lla = camera_to_geodetic(STATION, out.pos_cam_m)  # type: ignore[arg-type]
    assert (g.lat_deg, g.lon_deg, g.alt_ellipsoid_m) == pytest.approx(tuple(lla), abs=1e-9)
    assert g.alt_msl_m == pytest.approx(g.alt_ellipsoid_m - 48.5)
    # runway heading 090: flying east at 60 m/s, descending
    np.testing.assert_allclose(g.vel_ned_mps, [0.0, 60.0, DESCENT], atol=0.02)
    assert g.groundspeed_mps == pytest.approx(60.0, abs=0.02)
    assert g.course_deg == pytest.approx(90.0, abs=0.05)


def test_sigmas_from_covariance() -> None:
    pos = on_glide_path(STATION, 1000.0)
    out = track_at(STATION, pos, np.array([60.0, 0.0, -DESCENT]), 1.0)
    g = guidance_from_track(out, STATION)
    assert g is not None
    cov = out.cov_cam_m2
    assert cov is not None
    # total variance is rotation invariant
    assert g.sigma_h_m**2 + g.sigma_v_m**2 == pytest.approx(float(np.trace(cov)), rel=1e-9)
    # the camera looks nearly horizontally along the approach: range error is horizontal
    assert g.sigma_h_m > 4.9 and g.sigma_v_m < 1.0
    assert g.sigma_range_m == pytest.approx(5.0, abs=0.05)
    assert g.sigma_speed_mps is None and g.protection_level_m == 12.0


def test_velocity_covariance_gives_speed_sigma() -> None:
    out = track_at(STATION, on_glide_path(STATION, 900.0), np.array([60.0, 0.0, -3.0]), 1.0)
    out = replace(out, cov_vel_cam_m2ps2=np.eye(3) * 0.25)
    g = guidance_from_track(out, STATION)
    assert g is not None and g.sigma_speed_mps is not None
    assert g.sigma_speed_mps**2 + 0.25 == pytest.approx(0.75, rel=1e-9)


def test_no_position_is_none() -> None:
    out = TrackOutput(seq=3, t_s=1.0, valid=False, status=TrackStatus.SEARCHING)
    assert guidance_from_track(out, STATION) is None


@pytest.mark.parametrize(
    "field,value",
    [
        ("pos_cam_m", np.array([np.nan, 0.0, 900.0])),
        ("vel_cam_mps", np.array([0.0, np.inf, 1.0])),
        ("cov_cam_m2", np.full((3, 3), np.nan)),
        ("cov_cam_m2", np.ones((2, 2))),
        ("vel_cam_mps", None),
        ("protection_level_m", float("nan")),
    ],
    ids=["nan-pos", "inf-vel", "nan-cov", "bad-cov-shape", "no-vel", "nan-pl"],
)
def test_non_finite_or_malformed_is_invalid(field: str, value: object) -> None:
    out = track_at(STATION, on_glide_path(STATION, 900.0), np.array([60.0, 0.0, -3.0]), 1.0)
    kwargs: dict[str, Any] = {field: value}
    g = guidance_from_track(replace(out, **kwargs), STATION)
    assert g is not None and not g.valid and not g.numbers_finite()


def test_invalid_track_stays_invalid() -> None:
    out = track_at(
        STATION, on_glide_path(STATION, 900.0), np.array([60.0, 0.0, -3.0]), 1.0, valid=False
    )
    g = guidance_from_track(out, STATION)
    assert g is not None and not g.valid and g.numbers_finite()


def test_past_threshold_has_no_time_to_threshold() -> None:
    out = track_at(STATION, np.array([50.0, 0.0, 10.0]), np.array([60.0, 0.0, -3.0]), 1.0)
    g = guidance_from_track(out, STATION)
    assert g is not None and g.time_to_threshold_s is None and g.distance_to_threshold_m < 0
