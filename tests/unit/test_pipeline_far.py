"""Far range while tracking: the wing line measured where the track predicts it.

A far aircraft's blob in the mask is often not its own: joined to cloud residue (too large for
the gate) or only the fuselage (too small). The chain then measures the wing as a thin line
through the fuselage found near the prediction (service.pipeline._measure_line_at)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from calibration.camera_file import CameraIntrinsics
from service.frame import Frame
from service.pipeline import ChainConfig, _measure, _measure_line_at, initial_state
from service.vision.background import BackgroundModel
from service.vision.target import Expectation

CAM = CameraIntrinsics.from_fov(640, 360, 10.0)
B = 8.5
SKY = 170.0
V0 = 181.0


def far_frame(
    left_u: float,
    right_u: float,
    *,
    wing_dn: float,
    rng: np.random.Generator,
    noise_dn: float = 1.0,
) -> np.ndarray:
    """(360, 640) float32 frame - sky: a dark anti-aliased wing line 0.4 px thick from left_u
    to right_u at row V0, a fuselage (2 x 1.3 px half axes, -60 DN) at the midpoint, PSF blur
    (sigma 0.7 px) and white noise of noise_dn."""
    up = 8
    h, w = 360, 640
    hi = np.zeros((h * up, w * up), np.float32)
    y0, y1 = int((V0 - 0.2) * up), int((V0 + 0.2) * up)
    hi[y0:y1, int(left_u * up) : int(right_u * up)] = wing_dn
    cu = 0.5 * (left_u + right_u)
    cv2.ellipse(hi, (int(cu * up), int(V0 * up)), (2 * up, int(1.3 * up)), 0, 0, 360, -60.0, -1)
    small = cv2.resize(hi, (w, h), interpolation=cv2.INTER_AREA)
    img = np.asarray(cv2.GaussianBlur(small, (0, 0), 0.7), dtype=np.float32)
    return img + rng.normal(0.0, noise_dn, img.shape).astype(np.float32)


def test_line_at_the_prediction_finds_the_tips_from_an_offset_guess() -> None:
    rng = np.random.default_rng(7)
    errors = []
    for k in range(10):
        left = 300.0 + 0.17 * k
        right = left + 18.4
        diff = far_frame(left, right, wing_dn=-60.0, rng=rng)
        # the prediction 2 px right and 1 px up of the fuselage, its span 10 % long
        centre = np.array([0.5 * (left + right) + 2.0, V0 - 1.0])
        expect = Expectation(centre, 1.1 * 18.4, 40.0)
        meas = _measure_line_at(diff, (0, 0), expect, 1.0)
        assert meas is not None
        errors.append(meas.span_px - 18.4)
        assert abs(meas.tips_uv[0, 0] - left) < 1.2 and abs(meas.tips_uv[1, 0] - right) < 1.2
        assert abs(meas.tips_uv[:, 1] - V0).max() < 1.0
    assert abs(float(np.median(errors))) < 0.6


def test_line_at_the_prediction_needs_a_wing_there() -> None:
    # Only noise near the prediction: nothing is measured.
    rng = np.random.default_rng(8)
    diff = rng.normal(0.0, 1.0, (360, 640)).astype(np.float32)
    expect = Expectation(np.array([320.0, V0]), 18.4, 40.0)
    assert _measure_line_at(diff, (0, 0), expect, 1.0) is None


@pytest.mark.parametrize("at_prediction", [True, False])
def test_far_track_measures_a_wing_the_mask_does_not_hold(at_prediction: bool) -> None:
    # A faint wing (12 DN x 0.4 px: ~2.6 DN at its core after the blur, under the mask's
    # 3 DN floor) in quiet sky (0.5 DN noise): the mask holds only the fuselage, shorter
    # than half the predicted span, so there is no candidate; the wing's summed profile
    # still stands 5 noise sigmas above the sky, so the line through the fuselage shows it.
    rng = np.random.default_rng(9)
    left, right = 300.3, 318.7
    diff = far_frame(left, right, wing_dn=-12.0, rng=rng, noise_dn=0.5)
    frame = np.clip(np.round(SKY + diff), 0, 255).astype(np.uint8)
    cfg = ChainConfig(wingspan_m=B, line_at_prediction=at_prediction)
    state = initial_state(CAM, cfg)
    bg = BackgroundModel(np.full((360, 640), SKY, np.float32), 0.5)
    expect = Expectation(np.array([0.5 * (left + right) + 1.0, V0]), 19.0, 30.0)
    gate = (250, 140, 370, 240)
    target, meas, _, _, _ = _measure(state, bg, Frame(frame, 0.0, 0), gate, expect)
    assert target is None
    if not at_prediction:
        assert meas is None
        return
    assert meas is not None
    assert abs(meas.span_px - 18.4) < 1.5
