"""Differencing and binarisation (paper B section 2.1, steps 1-2): the OpenCV passes give
exactly the mask of the plain numpy expressions they replace."""

import cv2
import numpy as np
import pytest

from service.vision.foreground import difference, foreground_mask


def _reference_mask(
    diff: np.ndarray,
    noise_sigma: float,
    k_sigma: float,
    min_threshold: float,
    edge: np.ndarray | None,
    shake_px: float,
    highpass_px: int,
) -> np.ndarray:
    """|diff - blur(diff)| - shake_px * edge > max(k noise, floor), closed 3x3 (numpy)."""
    thr = max(k_sigma * noise_sigma, min_threshold)
    absd = np.abs(diff)
    if highpass_px > 1:
        k = highpass_px | 1
        absd = np.abs(diff - cv2.blur(diff, (k, k), borderType=cv2.BORDER_REFLECT))
    if edge is not None and shake_px > 0:
        absd = absd - shake_px * edge
    mask = np.where(absd > thr, 255, 0).astype(np.uint8)
    return np.asarray(cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8)))


@pytest.mark.parametrize(
    ("highpass_px", "shake_px"),
    [(0, 0.0), (31, 0.0), (31, 0.5), (5, 0.37), (0, 1.3), (5, 0.25), (0, 2.0)],
    ids=["plain", "highpass", "highpass+shake", "small-box+odd-shake", "shake-only",
         "small-box+quarter-shake", "double-shake-only"],
)  # fmt: skip
def test_mask_equals_the_numpy_expression(highpass_px: int, shake_px: float) -> None:
    rng = np.random.default_rng(highpass_px + int(10 * shake_px))
    for _ in range(25):
        h, w = (int(v) for v in rng.integers(4, 120, 2))
        gray = rng.integers(0, 256, (h, w)).astype(np.uint8)
        bg = (gray + rng.normal(0.0, 3.0, (h, w))).astype(np.float32)
        diff = difference(gray, bg)
        assert np.array_equal(diff, gray.astype(np.float32) - bg)
        edge = np.abs(rng.normal(0.0, 4.0, (h, w))).astype(np.float32)
        sigma = float(rng.uniform(0.3, 3.0))
        got = foreground_mask(diff, sigma, 3.5, 3.0, edge=edge, shake_px=shake_px,
                              highpass_px=highpass_px).mask  # fmt: skip
        want = _reference_mask(diff, sigma, 3.5, 3.0, edge, shake_px, highpass_px)
        assert np.array_equal(got, want)


def test_threshold_is_compared_like_numpy_at_a_pixel_value() -> None:
    # A threshold exactly at (or one float64 step around) a pixel's value: strictly above
    # it is foreground, in float32 as numpy compares a float32 array with a Python float.
    diff = np.array([[0.0, 2.5, 3.0000001, 7.25]], np.float32)
    for thr in (2.5, float(np.nextafter(2.5, 0.0)), float(np.nextafter(2.5, 9.0)), 3.0):
        got = foreground_mask(diff, 1.0, 0.0, thr).mask
        want = _reference_mask(diff, 1.0, 0.0, thr, None, 0.0, 0)
        assert np.array_equal(got, want)


@pytest.mark.parametrize("shake_px", [0.125, 0.5, 1.0, 4.0])
def test_fused_shake_term_is_the_numpy_expression_bit_for_bit(shake_px: float) -> None:
    # foreground_mask takes |...| - shake_px * edge in one cv2.scaleAdd pass for a power of
    # two shake_px: the product is exact, so a fused multiply-add rounds as numpy does.
    rng = np.random.default_rng(int(8 * shake_px))
    absd = np.abs(rng.normal(0.0, 3.0, (97, 203))).astype(np.float32)
    edge = np.abs(rng.normal(0.0, 5.0, (97, 203))).astype(np.float32)
    edge[rng.random(edge.shape) < 0.3] = 0.0
    got = cv2.scaleAdd(edge, -shake_px, absd)
    want = absd - np.float32(shake_px) * edge
    assert np.array_equal(got.view(np.uint32), want.view(np.uint32))
