"""Heading compensation: the wing's angle to the line of sight from the track's velocity."""

from __future__ import annotations

import math

import numpy as np
import pytest

from service.tracking.heading import (
    HeadingCorrection,
    compensate_fix,
    heading_correction,
    span_factor,
    span_factor_sigma,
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


def _fix_at_400m() -> tuple[CameraFix, float]:
    """A fix 400 m out with 2 m of range sigma and 5 cm across, and its range."""
    pos = np.array([10.0, -20.0, 400.0])
    r = float(np.linalg.norm(pos))
    u = pos / r
    cov = 2.0**2 * np.outer(u, u) + 0.05**2 * (np.eye(3) - np.outer(u, u))
    return CameraFix(1.0, pos, cov, r, 2.0), r


def test_compensate_fix_shortens_the_range_and_widens_its_sigma() -> None:
    fix, r = _fix_at_400m()
    pos, u = fix.pos_cam_m, fix.pos_cam_m / r
    out = compensate_fix(fix, HeadingCorrection(0.95, 0.32, 0.01))
    assert out.range_m == pytest.approx(0.95 * r)
    np.testing.assert_allclose(out.pos_cam_m, 0.95 * pos)
    assert out.sigma_range_m == pytest.approx(math.hypot(0.95 * 2.0, r * 0.01))
    assert math.sqrt(float(u @ out.cov_cam_m2 @ u)) == pytest.approx(out.sigma_range_m)
    assert np.all(np.linalg.eigvalsh(out.cov_cam_m2) > 0)
    same = compensate_fix(fix, HeadingCorrection(math.nan, 0.0, 0.0))
    assert same is fix


@pytest.mark.parametrize("yaw_deg", [-20.0, -7.0, 0.0, 3.0, 10.0, 20.0])
@pytest.mark.parametrize("chord_m", [0.0, 0.45, 0.9])
def test_span_model_recovers_the_range_of_a_yawed_wing_whose_tip_chord_shows(
    yaw_deg: float, chord_m: float
) -> None:
    # The measured span holds b cos psi + c |sin psi| (outermost points, the tip chord seen
    # beyond the mid-chord tips): R_meas = R b / (b cos psi + c |sin psi|).
    b, r_true = 8.5, 250.0
    a = math.radians(yaw_deg)
    pos = np.array([0.0, 0.0, r_true])
    vel = 30.0 * np.array([math.sin(a), 0.0, -math.cos(a)])
    r_meas = r_true * b / (b * math.cos(a) + chord_m * abs(math.sin(a)))
    corr = heading_correction(pos, vel, VEL_COV, chord_ratio=chord_m / b)
    assert corr is not None
    assert corr.factor == pytest.approx(span_factor(a, chord_m / b), abs=1e-12)
    assert r_meas * corr.factor == pytest.approx(r_true, rel=1e-9)


def test_span_factor_is_even_in_the_yaw_and_paper_b_without_chord() -> None:
    for a in (0.05, 0.2, 0.35):
        assert span_factor(a, 0.06) == pytest.approx(span_factor(-a, 0.06))
        assert span_factor(a) == pytest.approx(math.cos(a))
    assert span_factor(0.0, 0.06) == 1.0


def test_span_factor_sigma_matches_the_spread_of_g_under_yaw_and_chord_errors() -> None:
    rng = np.random.default_rng(7)
    psi, s_psi, k, s_k = math.radians(18.0), math.radians(1.5), 0.05, 0.02
    draws = [
        span_factor(psi + rng.normal(0.0, s_psi), k + rng.normal(0.0, s_k)) for _ in range(20000)
    ]
    assert span_factor_sigma(psi, s_psi, k, s_k) == pytest.approx(float(np.std(draws)), rel=0.05)
    # Near zero yaw the chord term's kink makes the yaw error count at k per radian.
    near = [span_factor(rng.normal(0.0, s_psi), k) for _ in range(20000)]
    assert span_factor_sigma(0.0, s_psi, k) >= 0.9 * float(np.std(near))


def test_compensate_fix_can_leave_the_sigma_to_the_range_floor() -> None:
    fix, r = _fix_at_400m()
    out = compensate_fix(fix, HeadingCorrection(0.95, 0.32, 0.01), add_sigma=False)
    assert out.range_m == pytest.approx(0.95 * r)
    assert out.sigma_range_m == pytest.approx(0.95 * 2.0)


def test_the_fade_drops_a_corner_much_smaller_than_its_blur() -> None:
    # The span model's empirical corner fade w (service.tracking.heading; the area method
    # itself shows sub-pixel corners in full, tests/unit/vision/test_wingtips_chord.py).
    k, r0 = 0.9 / 8.5, 0.5 / 120.0  # 0.9 m chord seen, 0.5 px blur on a 120 px span
    tiny, big = math.radians(0.5), math.radians(20.0)
    # 0.5 deg: a 0.05 px corner, faded out; 20 deg: 2 px, kept in full.
    assert span_factor(tiny, k, r0) == pytest.approx(math.cos(tiny), abs=1e-6)
    assert span_factor(big, k, r0) == pytest.approx(span_factor(big, k), rel=2e-3)
    assert math.cos(big) < span_factor(big, k, r0)
