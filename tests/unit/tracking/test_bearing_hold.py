"""service.tracking.bearing_hold: bearing-only fixes move the bearing, not the range."""

from __future__ import annotations

import math

import numpy as np

from calibration.camera_file import CameraIntrinsics
from service.geometry.pinhole import project_points
from service.geometry.wingspan_range import fix_from_measurement
from service.tracking.bearing_hold import (
    BEARING_RANGE_SIGMA_FRAC,
    bearing_fix,
    bearing_measurement,
    bearing_nis,
    is_bearing_fix,
    is_bearing_measurement,
)
from service.tracking.filter import ApproachFilter
from service.tracking.output import TrackStatus, WingspanMeasurement
from tests.unit.tracking._approach import F_PX, WINGSPAN_M, make_fix, true_pos

CAM = CameraIntrinsics(
    np.array([[F_PX, 0.0, 640.0], [0.0, F_PX, 360.0], [0.0, 0.0, 1.0]]), np.zeros(5), (1280, 720)
)


def test_fix_lies_on_the_ray_at_the_given_range() -> None:
    pos = np.array([30.0, -100.0, 2400.0])
    uv = project_points(CAM, pos.reshape(1, 3))[0]
    fix = bearing_fix(CAM, uv, 2000.0, 1.0, 3.0)
    assert fix is not None
    assert math.isclose(float(np.linalg.norm(fix.pos_cam_m)), 2000.0, rel_tol=1e-9)
    u = pos / np.linalg.norm(pos)
    assert float(np.linalg.norm(fix.pos_cam_m / 2000.0 - u)) < 1e-9
    assert math.isclose(fix.sigma_range_m, BEARING_RANGE_SIGMA_FRAC * 2000.0)
    # Across the line of sight: sigma_px at the range.
    e = np.cross(u, [0.0, 1.0, 0.0])
    e /= np.linalg.norm(e)
    assert math.isclose(math.sqrt(float(e @ fix.cov_cam_m2 @ e)), 2000.0 / F_PX, rel_tol=1e-6)
    assert is_bearing_fix(fix)
    assert fix.t_s == 3.0


def test_span_fixes_are_not_bearing_fixes() -> None:
    meas = WingspanMeasurement(np.array([[600.0, 360.0], [615.0, 360.0]]), 15.0, 1.5, 0.5)
    fix = fix_from_measurement(CAM, meas, WINGSPAN_M, 0.0)
    assert fix is not None and not is_bearing_fix(fix)
    assert not is_bearing_measurement(meas)
    assert not is_bearing_fix(None)


def test_measurement_marker_round_trip() -> None:
    meas = bearing_measurement(np.array([600.0, 300.0]), 14.0)
    assert meas is not None and is_bearing_measurement(meas)
    assert np.allclose(meas.tips_uv.mean(axis=0), [600.0, 300.0])
    assert math.isclose(meas.span_px, 14.0)
    assert bearing_measurement(np.array([np.nan, 300.0]), 14.0) is None
    assert bearing_measurement(np.array([600.0, 300.0]), 0.0) is None
    assert bearing_fix(CAM, np.array([600.0, 300.0]), -1.0, 1.0, 0.0) is None
    assert bearing_fix(CAM, np.array([600.0, 300.0]), 2000.0, 0.0, 0.0) is None


def test_filter_follows_the_bearing_and_keeps_the_range() -> None:
    """A confirmed track on span fixes, then bearing-only fixes placed (by mistake of the
    caller) 30 % short: the range moves by much less than a percent of that, while the
    bearing follows a sideways drift of the aircraft."""
    filt = ApproachFilter()
    rng = np.random.default_rng(7)
    track = None
    t = 0.0
    for k in range(60):
        t = k / 30.0
        track = filt.advance(track, make_fix(true_pos(t), t, rng), t)
    assert track is not None and track.status == TrackStatus.CONFIRMED
    r_before = float(np.linalg.norm(track.x[:3]))
    for k in range(60, 90):
        t = k / 30.0
        pos = true_pos(t) + np.array([0.1 * (k - 60), 0.0, 0.0])  # drifting right, 3 m/s
        uv = project_points(CAM, pos.reshape(1, 3))[0]
        pred = filt.predict(track, t)
        assert bearing_nis(CAM, pred.pos_cam_m, pred.cov_cam_m2, uv, 0.5) < 9.21
        fix = bearing_fix(CAM, uv, 0.7 * float(np.linalg.norm(pred.pos_cam_m)), 0.5, t)
        track = filt.advance(track, fix, t)
        assert track is not None
    r_true = float(np.linalg.norm(true_pos(t)))
    r_after = float(np.linalg.norm(track.x[:3]))
    # The range follows the process model: the 30 % short fixes moved it by < 1 %.
    expected = r_before - 30.0 * 1.0  # 1 s at 30 m/s
    assert abs(r_after - expected) / r_true < 0.01
    # The bearing: the track's image point is within 0.5 px of the aircraft's.
    uv_trk = project_points(CAM, track.x[:3].reshape(1, 3))[0]
    uv_true = project_points(CAM, (true_pos(t) + np.array([2.9, 0.0, 0.0])).reshape(1, 3))[0]
    assert float(np.linalg.norm(uv_trk - uv_true)) < 0.5


def test_gate_of_the_bearing() -> None:
    pos = np.array([12.0, -100.0, 2000.0])
    cov = np.diag([1.0, 1.0, 400.0])  # 1 m across: ~1.8 px at 2 km
    uv = project_points(CAM, pos.reshape(1, 3))[0]
    assert bearing_nis(CAM, pos, cov, uv, 1.0) < 1e-9
    assert bearing_nis(CAM, pos, cov, uv + np.array([2.0, 0.0]), 1.0) < 9.21
    assert bearing_nis(CAM, pos, cov, uv + np.array([20.0, 0.0]), 1.0) > 9.21
    assert math.isinf(bearing_nis(CAM, np.array([0.0, 0.0, -5.0]), cov, uv, 1.0))
    assert math.isinf(bearing_nis(CAM, pos, cov, np.array([np.nan, 0.0]), 1.0))
