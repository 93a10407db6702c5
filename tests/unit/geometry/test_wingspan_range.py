"""Paper B section 2.2: range from the subtended angle and position from the pinhole model."""

import math

import numpy as np
import pytest

from calibration.camera_file import CameraIntrinsics
from service.geometry.pinhole import pixel_rays, project_points
from service.geometry.wingspan_range import (
    fix_from_measurement,
    project_wing_tips,
    range_from_angle_m,
    subtended_angle_rad,
    wing_tip_points_m,
)
from service.tracking.output import WingspanMeasurement

B = 8.5
PLAIN = CameraIntrinsics.from_fov(1280, 720, 20.0)
DISTORTED = CameraIntrinsics.from_fov(1280, 720, 20.0, np.array([-0.05, 0.02, 0.001, -0.001, 0.0]))


def _meas(tips: np.ndarray, sigma: float = 0.1) -> WingspanMeasurement:
    return WingspanMeasurement(tips, float(np.linalg.norm(tips[1] - tips[0])), sigma, 1.0)


def test_range_formula_matches_isoceles_triangle() -> None:
    # A wing of span b seen face-on at distance R subtends 2 atan(b / 2R).
    for r in (50.0, 300.0, 2500.0):
        angle = 2.0 * math.atan(B / (2.0 * r))
        assert range_from_angle_m(B, angle) == pytest.approx(r, rel=1e-12)


@pytest.mark.parametrize("cam", [PLAIN, DISTORTED], ids=["plain", "distorted"])
@pytest.mark.parametrize(
    "pos",
    [(0.0, 0.0, 300.0), (40.0, -25.0, 1200.0), (-180.0, 60.0, 2400.0), (9.0, 3.0, 60.0)],
    ids=["centre-300", "off-1200", "corner-2400", "near-60"],
)
def test_round_trip_point_to_pixels_to_position(
    cam: CameraIntrinsics, pos: tuple[float, float, float]
) -> None:
    p = np.array(pos)
    for bank in (0.0, 0.3):
        tips = project_wing_tips(cam, p, B, bank)
        fix = fix_from_measurement(cam, _meas(tips), B, 1.5)
        assert fix is not None
        assert fix.t_s == 1.5
        np.testing.assert_allclose(fix.pos_cam_m, p, rtol=1e-7, atol=1e-6)
        assert fix.range_m == pytest.approx(float(np.linalg.norm(p)), rel=1e-8)


def test_wing_perpendicular_to_line_of_sight() -> None:
    p = np.array([100.0, -30.0, 900.0])
    tips = wing_tip_points_m(p, B, 0.4)
    assert float(np.linalg.norm(tips[1] - tips[0])) == pytest.approx(B)
    assert float((tips[1] - tips[0]) @ p) == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(tips.mean(axis=0), p)


def test_subtended_angle_uses_undistorted_rays() -> None:
    p = np.array([150.0, 80.0, 1000.0])
    tips = project_wing_tips(DISTORTED, p, B)
    expected = 2.0 * math.atan(B / 2.0 / float(np.linalg.norm(p)))
    assert subtended_angle_rad(DISTORTED, tips) == pytest.approx(expected, rel=1e-8)
    # Ignoring the distortion would give another angle: the test can tell the two apart.
    assert subtended_angle_rad(PLAIN, tips) != pytest.approx(expected, rel=1e-4)


def test_covariance_range_sigma_grows_as_range_squared() -> None:
    sig = []
    for r in (300.0, 600.0, 1200.0):
        tips = project_wing_tips(PLAIN, np.array([0.0, 0.0, r]), B)
        fix = fix_from_measurement(PLAIN, _meas(tips, sigma=0.2), B, 0.0)
        assert fix is not None
        assert fix.sigma_range_m == pytest.approx(r**2 * 0.2 / (PLAIN.fx * B), rel=1e-3)
        # Along the line of sight the covariance holds the range variance.
        u = fix.pos_cam_m / np.linalg.norm(fix.pos_cam_m)
        assert float(u @ fix.cov_cam_m2 @ u) == pytest.approx(fix.sigma_range_m**2, rel=1e-9)
        assert np.all(np.linalg.eigvalsh(fix.cov_cam_m2) > 0)
        sig.append(fix.sigma_range_m)
    assert sig[1] / sig[0] == pytest.approx(4.0, rel=1e-3)


def test_degenerate_tips_give_none() -> None:
    tips = np.array([[640.0, 360.0], [640.0, 360.0]])
    assert fix_from_measurement(PLAIN, _meas(tips), B, 0.0) is None


def test_pixel_rays_are_unit_and_reproject() -> None:
    p = np.array([[10.0, 5.0, 100.0], [-30.0, 20.0, 400.0]])
    uv = project_points(DISTORTED, p)
    rays = pixel_rays(DISTORTED, uv)
    np.testing.assert_allclose(np.linalg.norm(rays, axis=1), 1.0)
    np.testing.assert_allclose(rays, p / np.linalg.norm(p, axis=1, keepdims=True), atol=1e-9)
