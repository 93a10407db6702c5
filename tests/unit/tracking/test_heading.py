"""Heading compensation: the wing's angle to the line of sight from the track's velocity."""

from __future__ import annotations

import math

import numpy as np
import pytest

from service.tracking.heading import (
    HeadingCorrection,
    compensate_fix,
    heading_correction,
    wing_direction_cam,
)
from service.tracking.output import CameraFix

VEL_COV = np.eye(3) * 1e-6


@pytest.mark.parametrize("yaw_deg", [0.0, 5.0, 10.0, 20.0, -15.0])
def test_factor_is_cos_of_the_wing_angle_to_the_line_of_sight(yaw_deg: float) -> None:
    # Camera looks along +z, aircraft straight ahead flying towards the camera, path turned
    # by yaw_deg about the vertical.
    a = math.radians(yaw_deg)
    pos = np.array([0.0, 0.0, 500.0])
    vel = 30.0 * np.array([math.sin(a), 0.0, -math.cos(a)])
    corr = heading_correction(pos, vel, VEL_COV)
    assert corr is not None
    assert corr.factor == pytest.approx(math.cos(a), abs=1e-9)
    assert abs(corr.yaw_rel_los_rad) == pytest.approx(abs(a), abs=1e-9)


def test_crab_turns_the_wing_although_the_path_is_straight() -> None:
    pos = np.array([0.0, 0.0, 300.0])
    vel = np.array([0.0, 0.0, -30.0])
    corr = heading_correction(pos, vel, VEL_COV, crab_rad=math.radians(20.0))
    assert corr is not None
    assert corr.factor == pytest.approx(math.cos(math.radians(20.0)), abs=1e-9)


def test_velocity_uncertainty_becomes_factor_uncertainty() -> None:
    pos = np.array([0.0, 0.0, 300.0])
    vel = 30.0 * np.array([math.sin(0.2), 0.0, -math.cos(0.2)])
    tight = heading_correction(pos, vel, np.eye(3) * 0.01)
    loose = heading_correction(pos, vel, np.eye(3) * 25.0)
    assert tight is not None and loose is not None
    assert loose.sigma_factor > 10 * tight.sigma_factor
    crab = heading_correction(pos, vel, np.eye(3) * 0.01, crab_sigma_rad=0.1)
    assert crab is not None and crab.sigma_factor > tight.sigma_factor


@pytest.mark.parametrize(
    "vel",
    [
        np.zeros(3),
        np.array([0.0, 1.0, 0.0]),
        np.array([np.nan, 0.0, -30.0]),
        np.array([0.0, -30.0, 0.0]),
    ],
    ids=["still", "slow", "nan", "vertical"],
)
def test_no_correction_without_a_usable_velocity(vel: np.ndarray) -> None:
    assert heading_correction(np.array([0.0, 0.0, 300.0]), vel, VEL_COV) is None


def test_wing_direction_is_horizontal_and_perpendicular_to_the_velocity() -> None:
    vel = np.array([3.0, 1.0, -30.0])
    d = wing_direction_cam(vel)
    assert d is not None
    assert float(d @ vel) == pytest.approx(0.0, abs=1e-9)
    assert d[1] == pytest.approx(0.0, abs=1e-12)
    assert float(np.linalg.norm(d)) == pytest.approx(1.0)


def test_compensate_fix_shortens_the_range_and_widens_its_sigma() -> None:
    pos = np.array([10.0, -20.0, 400.0])
    r = float(np.linalg.norm(pos))
    u = pos / r
    cov = 2.0**2 * np.outer(u, u) + 0.05**2 * (np.eye(3) - np.outer(u, u))
    fix = CameraFix(1.0, pos, cov, r, 2.0)
    out = compensate_fix(fix, HeadingCorrection(0.95, 0.32, 0.01))
    assert out.range_m == pytest.approx(0.95 * r)
    np.testing.assert_allclose(out.pos_cam_m, 0.95 * pos)
    assert out.sigma_range_m == pytest.approx(math.hypot(0.95 * 2.0, r * 0.01))
    assert math.sqrt(float(u @ out.cov_cam_m2 @ u)) == pytest.approx(out.sigma_range_m)
    assert np.all(np.linalg.eigvalsh(out.cov_cam_m2) > 0)
    same = compensate_fix(fix, HeadingCorrection(math.nan, 0.0, 0.0))
    assert same is fix
