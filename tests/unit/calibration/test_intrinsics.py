"""Intrinsic calibration recovers a known distorted camera from rendered board views.

The views are rendered by tests/unit/calibration/synth.py (exact per-pixel distortion
mapping, 3x3 supersampling, blur, noise); the tolerances are the issue's acceptance bar.
"""

from __future__ import annotations

import functools
import math

import cv2
import numpy as np
import pytest

from calibration.board import parse_board_spec
from calibration.camera_file import CameraIntrinsics
from calibration.detect import BoardDetector, BoardView
from calibration.errors import CalibrationError
from calibration.fov import fov_from_focal
from calibration.intrinsics import MIN_VIEWS, IntrinsicsResult, calibrate_intrinsics
from tests.unit.calibration import synth

# (spec, fill, spread, whole): a checkerboard must be seen whole; ChArUco views may run off
# the image (partial views), which lets them reach the image corners.
BOARDS = {
    "checkerboard": ("checkerboard:9x6:30", 0.6, 1.3, True),
    "charuco": ("charuco:7x5:30:22:DICT_5X5_100", 0.75, 1.5, False),
}


def _poses(kind: str) -> list[synth.BoardPose]:
    spec_text, fill, spread, whole = BOARDS[kind]
    return synth.view_poses(synth.true_camera(), parse_board_spec(spec_text), fill, spread, whole)


@functools.cache
def rendered_views(kind: str) -> tuple[BoardView, ...]:
    spec = parse_board_spec(BOARDS[kind][0])
    cam = synth.true_camera()
    renderer = synth.Renderer(cam, spec)
    detector = BoardDetector(spec)
    rng = np.random.default_rng(20261213)
    views = []
    for i, pose in enumerate(_poses(kind)):
        view = detector.detect(renderer.render(pose, rng), f"view{i:02d}")
        if view is not None:
            views.append(view)
    return tuple(views)


@functools.cache
def calibrated(kind: str) -> IntrinsicsResult:
    spec = parse_board_spec(BOARDS[kind][0])
    return calibrate_intrinsics(rendered_views(kind), synth.true_camera().size_wh, spec)


@pytest.mark.parametrize("kind", sorted(BOARDS))
def test_detected_corners_are_sub_pixel(kind: str) -> None:
    spec = parse_board_spec(BOARDS[kind][0])
    cam = synth.true_camera()
    poses = _poses(kind)
    views = rendered_views(kind)
    assert len(views) == len(poses)
    for view in views:
        pose = poses[int(view.name[4:])]
        truth = synth.corners_uv(cam, spec, pose)
        # The checkerboard's corner order may start from either end (180 deg symmetry).
        err = min(
            np.abs(view.corners_uv - truth[view.ids]).max(),
            np.abs(view.corners_uv - truth[::-1][view.ids]).max(),
        )
        assert err < 0.3, f"{view.name}: corner error {err:.3f} px"


def _angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    return np.asarray(np.arccos(np.clip(np.sum(a * b, axis=1), -1.0, 1.0)), dtype=np.float64)


def pixel_rays(cam: CameraIntrinsics, uv: np.ndarray) -> np.ndarray:
    und = cv2.undistortPoints(
        uv.reshape(-1, 1, 2),
        cam.camera_matrix,
        cam.dist_coeffs,
        criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14),
    )
    xy = np.asarray(und, dtype=np.float64).reshape(-1, 2)
    return np.column_stack([xy, np.ones(len(xy))])


@pytest.mark.parametrize("kind", sorted(BOARDS))
def test_recovers_known_camera(kind: str) -> None:
    res = calibrated(kind)
    true = synth.true_camera()
    k = res.camera.camera_matrix
    assert k[0, 0] == pytest.approx(true.k[0, 0], rel=0.002)
    assert k[1, 1] == pytest.approx(true.k[1, 1], rel=0.002)
    assert abs(k[0, 2] - true.k[0, 2]) < 1.0
    assert abs(k[1, 2] - true.k[1, 2]) < 1.0
    w, h = true.size_wh
    true_fov = fov_from_focal(w, h, true.k[0, 0], true.k[1, 1])
    assert res.fov.hfov_deg == pytest.approx(true_fov.hfov_deg, abs=0.05)
    assert res.fov.vfov_deg == pytest.approx(true_fov.vfov_deg, abs=0.05)
    assert res.fov.dfov_deg == pytest.approx(true_fov.dfov_deg, abs=0.05)
    assert res.camera.hfov_deg == pytest.approx(res.fov.hfov_deg, abs=1e-9)
    assert res.rms_px < 0.3
    # Distortion where it was measured: the angle between the rays of two seen corners (what
    # a wingspan subtends) from the estimated model matches the true one to 0.2 %. Beyond
    # the seen area the polynomial is extrapolated, which the coverage warning is for.
    seen = np.concatenate(res.corners_uv)
    true_rays = np.column_stack([synth.undistort_pixels(true, seen), np.ones(len(seen))])
    est_rays = pixel_rays(res.camera, seen)
    pairs = np.random.default_rng(3).integers(0, len(seen), size=(3000, 2))
    true_ang = _angles(true_rays[pairs[:, 0]], true_rays[pairs[:, 1]])
    est_ang = _angles(est_rays[pairs[:, 0]], est_rays[pairs[:, 1]])
    wide = true_ang > math.radians(5.0)
    assert np.abs(est_ang[wide] / true_ang[wide] - 1.0).max() < 0.002


@pytest.mark.parametrize("kind", sorted(BOARDS))
def test_report_tables_and_coverage(kind: str) -> None:
    res = calibrated(kind)
    assert len(res.views) == len(rendered_views(kind))
    assert all(v.rms_px < 0.3 for v in res.views)
    assert max(v.tilt_deg for v in res.views) > 30.0
    assert min(v.tilt_deg for v in res.views) < 5.0  # the frontal view
    assert 0.5 < res.coverage <= 1.0
    assert all(r.shape == c.shape for r, c in zip(res.residuals_uv, res.corners_uv, strict=True))
    assert not any("RMS" in w or "too little tilt" in w for w in res.warnings)
    assert max(res.std_px[:2]) / res.camera.fx < 0.002


def test_too_few_views_says_how_many_more() -> None:
    spec = parse_board_spec(BOARDS["checkerboard"][0])
    views = rendered_views("checkerboard")[:3]
    with pytest.raises(CalibrationError, match=f"need >= {MIN_VIEWS} board views, got 3.*add 2"):
        calibrate_intrinsics(views, synth.true_camera().size_wh, spec)


def test_frontal_views_warn_about_tilt() -> None:
    spec = parse_board_spec(BOARDS["checkerboard"][0])
    cam = synth.true_camera()
    renderer = synth.Renderer(cam, spec)
    detector = BoardDetector(spec)
    rng = np.random.default_rng(7)
    views = []
    for i, frac in enumerate([(0.5, 0.5), (0.35, 0.35), (0.65, 0.35), (0.35, 0.65), (0.65, 0.65)]):
        pose = synth.board_pose(cam, spec, 3.0 * (i % 2), 2.0, 5.0 * i, frac, 1.0)
        view = detector.detect(renderer.render(pose, rng), f"flat{i}")
        assert view is not None
        views.append(view)
    res = calibrate_intrinsics(views, cam.size_wh, spec)
    text = " ".join(res.warnings)
    assert "too little tilt to fix the focal length" in text
    assert "only 5 views: 5 more recommended" in text
    assert "poor coverage" in text


def test_fixed_hfov_holds_focal_length() -> None:
    spec = parse_board_spec(BOARDS["checkerboard"][0])
    true = synth.true_camera()
    hfov = math.degrees(2 * math.atan(true.size_wh[0] / (2 * true.k[0, 0])))
    res = calibrate_intrinsics(
        rendered_views("checkerboard"), true.size_wh, spec, fix_hfov_deg=hfov
    )
    assert res.camera.fx == pytest.approx(true.k[0, 0], rel=1e-9)
    assert res.camera.fy == pytest.approx(true.k[0, 0], rel=1e-9)
    assert abs(res.camera.cx - true.k[0, 2]) < 1.5
    assert not any("too little tilt" in w for w in res.warnings)
