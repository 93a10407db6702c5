"""The fuselage test that tells an aircraft's wing from a uniform line (target.fuselage_peak)."""

from __future__ import annotations

import numpy as np

from calibration.camera_file import CameraIntrinsics
from service.geometry.wingspan_range import project_wing_tips
from service.vision.target import fuselage_peak
from tests.unit.vision.synthetic import coverage_image

CAM = CameraIntrinsics.from_fov(640, 360, 10.0)
B = 8.5
POS = np.array([4.0, -6.0, 400.0])


def _diff(rng: np.random.Generator) -> np.ndarray:
    cov = coverage_image(CAM, POS, B)
    return np.asarray(-80.0 * cov + rng.normal(0.0, 1.0, cov.shape), dtype=np.float32)


def test_an_aircraft_has_a_fuselage_at_its_midpoint() -> None:
    diff = _diff(np.random.default_rng(1))
    peak = fuselage_peak(diff, (0, 0), project_wing_tips(CAM, POS, B), 1.0)
    assert peak.ratio > 2.5
    assert abs(peak.offset_frac) < 0.03


def test_a_uniform_line_has_none() -> None:
    rng = np.random.default_rng(2)
    diff = np.asarray(rng.normal(0.0, 1.0, (360, 640)), dtype=np.float32)
    diff[180:182, 200:300] -= 40.0  # a cloud edge: same contrast all along
    peak = fuselage_peak(diff, (0, 0), np.array([[200.0, 180.5], [299.0, 180.5]]), 1.0)
    assert peak.ratio < 1.5


def test_a_tip_run_off_the_wing_moves_the_midpoint() -> None:
    diff = _diff(np.random.default_rng(3))
    tips = project_wing_tips(CAM, POS, B)
    span = float(np.hypot(*(tips[1] - tips[0])))
    stretched = tips.copy()
    stretched[0, 0] -= 0.35 * span  # the left tip continued along something beside the wing
    peak = fuselage_peak(diff, (0, 0), stretched, 1.0)
    assert abs(peak.offset_frac) > 0.1


def test_degenerate_tips_give_no_peak() -> None:
    diff = _diff(np.random.default_rng(4))
    same = np.array([[100.0, 100.0], [101.0, 100.0]])
    assert fuselage_peak(diff, (0, 0), same, 1.0).ratio == 0.0
