"""Exact camera-model solution: round trips through rendered views, the <= 1 % goal, bad input."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from calibration.camera_file import CameraIntrinsics
from service.errors import InputError
from service.mark.attitude import Attitude, level_from_camera
from service.mark.exact import fit_circle, solve_exact
from service.mark.measure import measure_mark
from service.mark.render import MarkScene, centre_pixel, project_rim, render_mark
from service.mark.study import SPAN_GOAL_PX, run_study, summarise

DEG = math.pi / 180.0
CAM = CameraIntrinsics.from_fov(640, 480, 50.0, np.array([-0.12, 0.03, 0.0, 0.0, 0.0]))


def test_level_from_camera_axes() -> None:
    r = level_from_camera(Attitude())
    assert np.allclose(r[:, 2], [1, 0, 0])  # optical axis forward
    assert np.allclose(r[:, 0], [0, 1, 0])  # image right = right wing
    r = level_from_camera(Attitude(camera_tilt_rad=90 * DEG))
    assert np.allclose(r[:, 2], [0, 0, 1])  # looking straight down
    r = level_from_camera(Attitude(pitch_rad=10 * DEG, camera_tilt_rad=10 * DEG))
    assert np.allclose(r[:, 2], [1, 0, 0])  # nose-up pitch cancels a down tilt
    assert np.allclose(r.T @ r, np.eye(3))


def test_fit_circle_recovers_a_noisy_circle() -> None:
    rng = np.random.default_rng(7)
    t = rng.uniform(0, 2 * math.pi, 200)
    pts = np.column_stack([3 + 5 * np.cos(t), -2 + 5 * np.sin(t)]) + rng.normal(0, 0.01, (200, 2))
    c, r, rms = fit_circle(pts)
    assert np.allclose(c, [3, -2], atol=5e-3)
    assert r == pytest.approx(5, abs=5e-3)
    assert rms == pytest.approx(0.01, rel=0.3)


def test_exact_rim_round_trip_is_exact() -> None:
    """Noise-free projected rim in, the true centre out (distortion, attitude, yaw)."""
    att = Attitude(8 * DEG, -6 * DEG, 12 * DEG, 30 * DEG)
    scene = MarkScene(250.0, 14 * DEG, 120.0)
    rim = project_rim(CAM, scene, att)
    ex = solve_exact(CAM, rim, att, scene.altitude_m, scene.diameter_m)
    assert ex.gr_m == pytest.approx(scene.gr_m, rel=1e-6)
    assert ex.sr_m == pytest.approx(scene.sr_m, rel=1e-6)
    assert ex.theta_rad == pytest.approx(scene.depression_rad, abs=1e-8)
    assert ex.approach_angle_rad == pytest.approx(14 * DEG, abs=1e-7)
    assert ex.bearing_rad == pytest.approx(2 * DEG, abs=1e-7)
    assert ex.altitude_from_diameter_m == pytest.approx(120.0, rel=1e-6)
    assert ex.diameter_at_altitude_m == pytest.approx(10.0, rel=1e-6)
    assert ex.d1_m == pytest.approx((scene.gr_m - 5.0) * math.sin(14 * DEG), rel=1e-6)
    assert ex.d2_m == pytest.approx((scene.gr_m - 5.0) * math.cos(14 * DEG), rel=1e-6)
    assert ex.circle_rms_m < 1e-6
    assert np.allclose(ex.centre_level_m, scene.centre_level_m, rtol=1e-6)


def test_ellipse_centre_is_not_the_mark_centre() -> None:
    """Why the exact solution fits a circle on the ground: at 45 deg from 20 m the image
    ellipse's centre is several pixels from the projected mark centre."""
    att = Attitude(0.0, 0.0, 0.0, 45 * DEG)
    scene = MarkScene(20.0, 0.0, 20.0)
    m = measure_mark(render_mark(CAM, scene, att))
    assert m is not None
    offset = np.linalg.norm(m.centre_uv - centre_pixel(CAM, scene, att))
    assert offset > 3.0
    ex = solve_exact(CAM, m.contour_uv, att, 20.0, 10.0)
    assert ex.gr_m == pytest.approx(20.0, rel=2e-3)


def test_wrong_altimeter_shows_in_the_diameter_cross_check() -> None:
    att = Attitude(0.0, 0.0, 0.0, 20 * DEG)
    scene = MarkScene(100.0 / math.tan(20 * DEG), 0.0, 100.0)
    rim = project_rim(CAM, scene, att)
    ex = solve_exact(CAM, rim, att, 110.0, 10.0)  # altimeter reads 10 % high
    assert ex.altitude_from_diameter_m == pytest.approx(100.0, rel=1e-6)
    assert ex.diameter_at_altitude_m == pytest.approx(11.0, rel=1e-6)
    no_d = solve_exact(CAM, rim, att, 110.0)
    assert no_d.altitude_from_diameter_m is None


GOOD_ATT = Attitude(0.0, 0.0, 0.0, 30 * DEG)


@pytest.mark.parametrize(
    ("att", "altitude_m", "diameter_m", "message"),
    [
        (GOOD_ATT, 0.0, 10.0, "altitude must be > 0"),
        (GOOD_ATT, math.nan, 10.0, "altitude must be > 0"),
        (GOOD_ATT, 100.0, -1.0, "diameter must be > 0"),
        (Attitude(pitch_rad=95 * DEG), 100.0, 10.0, "pitch must be strictly between -90 and 90"),
        (Attitude(roll_rad=math.inf), 100.0, 10.0, "roll must be a finite angle"),
        (Attitude(yaw_rad=200 * DEG), 100.0, 10.0, "yaw must be between -180 and 180"),
        (Attitude(camera_tilt_rad=-60 * DEG), 100.0, 10.0, "above the horizon"),
    ],
    ids=["h0", "h-nan", "d-neg", "pitch95", "roll-inf", "yaw200", "looking-up"],
)
def test_bad_input(att: Attitude, altitude_m: float, diameter_m: float, message: str) -> None:
    scene = MarkScene(100.0 / math.tan(30 * DEG), 0.0, 100.0)
    rim = project_rim(CAM, scene, GOOD_ATT)
    with pytest.raises(InputError, match=message):
        solve_exact(CAM, rim, att, altitude_m, diameter_m)


@pytest.mark.slow
def test_exact_gr_within_1pct_wherever_the_mark_spans_20px() -> None:
    """The issue's goal on the whole rendered grid (3-80 deg, 20-300 m, 4 attitudes, 2
    cameras): every view with a span >= 20 px is found, and its exact GR is within 1 %."""
    rows = run_study()
    big = [r for r in rows if r.true_span_px >= SPAN_GOAL_PX]
    assert len(big) > 150
    assert {r.scenario.depression_deg for r in big} >= {3.0, 45.0, 80.0}
    for r in big:
        assert r.found, r.scenario
        assert r.exact_gr_err_pct is not None
        assert abs(r.exact_gr_err_pct) <= 1.0, r.scenario
    # and the paper's model parts from the truth at steep angles, as the paper warns
    by_dep = {s.depression_deg: s for s in summarise(rows)}
    assert by_dep[80.0].paper_gr_err_pct[0] > 100.0
    assert by_dep[15.0].paper_gr_err_pct[0] < 10.0


@pytest.mark.parametrize(
    ("blur_px", "noise", "gradient"),
    [(1.0, 6.0, 0.0), (1.0, 6.0, 40.0)],
    ids=["blur1-noise6", "blur1-noise6-gradient40"],
)
def test_exact_survives_blur_noise_and_a_gradient(
    blur_px: float, noise: float, gradient: float
) -> None:
    rng = np.random.default_rng(11)
    for dep, h in ((5.0, 20.0), (30.0, 100.0), (60.0, 150.0)):
        att = Attitude(3 * DEG, -6 * DEG, 4 * DEG, (dep + 3) * DEG)
        scene = MarkScene(h / math.tan(dep * DEG), 6 * DEG, h)
        img = render_mark(CAM, scene, att).astype(np.float64)
        img = cv2.GaussianBlur(img, (0, 0), blur_px) + np.linspace(0, gradient, 640)[None, :]
        img = np.clip(img + rng.normal(0, noise, img.shape), 0, 255).astype(np.uint8)
        m = measure_mark(img)
        assert m is not None, (dep, h)
        ex = solve_exact(CAM, m.contour_uv, att, h)
        assert ex.gr_m == pytest.approx(scene.gr_m, rel=0.01), (dep, h)


@settings(max_examples=40, deadline=None)
@given(
    pitch=st.floats(-15, 15),
    roll=st.floats(-30, 30),
    yaw=st.floats(-170, 170),
    dep=st.floats(3, 80),
    h=st.floats(20, 300),
    rel_bearing=st.floats(-8, 8),
)
def test_exact_round_trip_property(
    pitch: float, roll: float, yaw: float, dep: float, h: float, rel_bearing: float
) -> None:
    """Any attitude and place with the rim in view: the projected rim solves back exactly."""
    # The camera looks at the mark: its tilt (dep + pitch) must be a valid one, <= 90 deg
    # (a larger one is an InputError: tests/integration/test_mark_range_cli.py).
    assume(dep + pitch <= 90.0)
    att = Attitude(pitch * DEG, roll * DEG, yaw * DEG, (dep + pitch) * DEG)
    scene = MarkScene(h / math.tan(dep * DEG), (yaw + rel_bearing) * DEG, h)
    try:
        rim = project_rim(CAM, scene, att, 360)
    except InputError:
        assume(False)
    w, hh = CAM.image_size_wh
    assume(rim.min() > 0 and rim[:, 0].max() < w and rim[:, 1].max() < hh)
    ex = solve_exact(CAM, rim, att, h, 10.0)
    assert ex.gr_m == pytest.approx(scene.gr_m, rel=1e-5)
    assert ex.altitude_from_diameter_m == pytest.approx(h, rel=1e-4)
    assert ex.bearing_rad == pytest.approx(rel_bearing * DEG, abs=1e-5)
