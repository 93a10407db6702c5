"""Differencing and binarisation (paper B section 2.1, steps 1-2).

The threshold comes from the measured noise of the difference image, not from a constant:
a thin wing at 2 km has only ~20 grey levels of contrast, and the sensor/compression noise
differs from camera to camera. The aircraft may be darker or brighter than the sky, or both
(sunlit edges, shaded undersides), so the mask is taken on |frame - background|.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from service.vision.background import F32Array, U8Array

# sigma = MAD / 0.6745 for Gaussian noise.
MAD_TO_SIGMA = 1.4826


@dataclass(frozen=True, slots=True)
class ForegroundMask:
    """diff: (h, w) float32 signed frame - background in the window; mask: (h, w) uint8 0/255.

    threshold: the grey-level threshold used; origin_xy: the window's top-left in the frame.
    """

    diff: F32Array
    mask: U8Array
    threshold: float
    origin_xy: tuple[int, int]


def difference(gray: U8Array, bg_mean: F32Array) -> F32Array:
    """Signed difference gray - bg in grey levels; both (h, w), result float32 (h, w)."""
    return np.asarray(cv2.subtract(gray.astype(np.float32), bg_mean), dtype=np.float32)


def robust_noise_sigma(diff: F32Array, step: int = 4) -> float:
    """1-sigma noise of a difference image from the median absolute deviation.

    Sub-sampled by `step` in both axes for speed; the aircraft covers a tiny fraction of the
    frame, so the median ignores it.
    """
    sample = diff[::step, ::step]
    if sample.size < 16:
        sample = diff
    med = float(np.median(sample))
    return float(MAD_TO_SIGMA * np.median(np.abs(sample - med)))


def foreground_mask(
    diff: F32Array,
    noise_sigma: float,
    k_sigma: float,
    min_threshold: float,
    origin_xy: tuple[int, int] = (0, 0),
) -> ForegroundMask:
    """Binarise |diff| > max(k_sigma * noise_sigma, min_threshold), then clean up.

    Clean-up: a 3x3 closing joins the pixels of a thin, broken wing line (opening would erase a
    one-pixel wing far away); isolated noise pixels are dropped later by component size.
    """
    thr = max(k_sigma * noise_sigma, min_threshold)
    absd = cv2.absdiff(diff, np.zeros_like(diff))
    _, binary = cv2.threshold(absd, thr, 255.0, cv2.THRESH_BINARY)
    mask = np.asarray(binary, dtype=np.uint8)
    mask = np.asarray(
        cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8)), dtype=np.uint8
    )
    return ForegroundMask(diff, mask, float(thr), origin_xy)
