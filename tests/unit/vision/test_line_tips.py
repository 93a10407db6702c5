"""Far-range wing tips from the grey levels of a thin line (service.vision.line_tips)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from service.vision.line_tips import fuselage_centre, measure_line_tips

H, W = 48, 64
V0 = 24.0


def far_aircraft(
    left_u: float, right_u: float, *, rng: np.random.Generator, block_dn: float = 0.0
) -> np.ndarray:
    """(H, W) float32 difference image: a dark anti-aliased wing line 0.4 px thick from
    left_u to right_u at row V0, a fuselage blob at the midpoint, PSF blur, noise, and
    (block_dn > 0) 8x8 block offsets like a compressed video's."""
    up = 8
    hi = np.zeros((H * up, W * up), np.float32)
    y0, y1 = int((V0 - 0.2) * up), int((V0 + 0.2) * up)
    hi[y0:y1, int(left_u * up) : int(right_u * up)] = -60.0
    cu = 0.5 * (left_u + right_u)
    cv2.ellipse(
        hi, (int(cu * up), int(V0 * up)), (int(1.6 * up), int(1.0 * up)), 0, 0, 360, -60.0, -1
    )
    small = cv2.resize(hi, (W, H), interpolation=cv2.INTER_AREA)
    img = np.asarray(cv2.GaussianBlur(small, (0, 0), 0.7), dtype=np.float32)
    img += rng.normal(0.0, 1.0, img.shape).astype(np.float32)
    if block_dn > 0:
        blocks = rng.uniform(-block_dn, block_dn, (H // 8, W // 8)).astype(np.float32)
        img += np.kron(blocks, np.ones((8, 8), np.float32))
    return np.asarray(img, dtype=np.float32)


@pytest.mark.parametrize("block_dn", [0.0, 2.0])
def test_span_of_a_thin_far_wing(block_dn: float) -> None:
    rng = np.random.default_rng(3)
    errors = []
    for k in range(20):
        left = 20.0 + 0.13 * k
        right = left + 18.4
        diff = far_aircraft(left, right, rng=rng, block_dn=block_dn)
        centre = fuselage_centre(diff, (0, 0), (10, 14, 54, 34))
        meas = measure_line_tips(diff, (0, 0), centre, np.array([1.0, 0.0]), 16.0, 1.0)
        assert meas is not None
        assert meas.tips_uv.shape == (2, 2) and meas.tips_uv[0, 0] < meas.tips_uv[1, 0]
        # on the wing's line, within the summed band (block offsets may move it by a pixel)
        assert abs(meas.tips_uv[0, 1] - V0) <= 1.5
        errors.append(meas.span_px - (right - left))
        assert meas.sigma_span_px > 0 and 0 < meas.quality <= 1
    err = np.asarray(errors)
    assert abs(float(np.median(err))) < 0.6
    assert float(np.std(err)) < 0.8


def test_no_wing_in_pure_noise() -> None:
    rng = np.random.default_rng(4)
    found = 0
    for _ in range(20):
        diff = rng.normal(0.0, 1.0, (H, W)).astype(np.float32)
        centre = fuselage_centre(diff, (0, 0), (10, 14, 54, 34))
        if measure_line_tips(diff, (0, 0), centre, np.array([1.0, 0.0]), 16.0, 1.0) is not None:
            found += 1
    assert found <= 1


def test_one_sided_feature_is_not_a_wing() -> None:
    # A line running from a blob out to one side only (a cloud edge ending in a knot).
    rng = np.random.default_rng(5)
    diff = far_aircraft(30.0, 48.0, rng=rng)
    diff[:, :29] = rng.normal(0.0, 1.0, (H, 29)).astype(np.float32)
    meas = measure_line_tips(diff, (0, 0), np.array([30.0, V0]), np.array([1.0, 0.0]), 16.0, 1.0)
    assert meas is None


@pytest.mark.parametrize("guess", [0.0, -3.0, float("nan"), float("inf")])
def test_bad_span_guess_is_refused(guess: float) -> None:
    diff = far_aircraft(20.0, 38.0, rng=np.random.default_rng(6))
    centre = np.array([29.0, V0])
    assert measure_line_tips(diff, (0, 0), centre, np.array([1.0, 0.0]), guess, 1.0) is None
