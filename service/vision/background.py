"""Adaptive sky background (paper B section 2.1, step 1: frame minus background frame).

The background is a float32 running average of the grey sky. It must follow drifting clouds
and slow illumination change but must not absorb the aircraft, which on a straight-in
approach hardly moves in the image. Two measures keep the aircraft out of it:

- selective update: pixels inside the tracked target's box (grown by a margin) keep their
  old background value;
- spatial initialisation: the first background is a large median of the first frame, which
  erases objects much smaller than the window, so an aircraft already in view at start is
  still found by differencing (a plain first-frame background would contain it).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

F32Array = npt.NDArray[np.float32]
U8Array = npt.NDArray[np.uint8]

BoxXYXY = tuple[int, int, int, int]


@dataclass(frozen=True, slots=True)
class BackgroundModel:
    """mean: (H, W) float32 grey background. Never written in place: updates return new models.

    noise_sigma: robust 1-sigma of (frame - background) in grey levels, smoothed over frames.
    frames_since_update: frames since the last full-frame update (updates are periodic).
    """

    mean: F32Array
    noise_sigma: float
    frames_since_update: int = 0

    @property
    def size_wh(self) -> tuple[int, int]:
        return int(self.mean.shape[1]), int(self.mean.shape[0])


def to_gray(image: U8Array) -> U8Array:
    """(H, W) uint8 grey or (H, W, 3) uint8 BGR -> (H, W) uint8 grey (a view if already grey)."""
    if image.ndim == 2:
        return image
    return np.asarray(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), dtype=np.uint8)


def init_background(gray: U8Array, median_px: int, noise_sigma: float) -> BackgroundModel:
    """First background: median of the first frame over a median_px window (odd, >= 3)."""
    k = max(3, median_px | 1)
    # medianBlur needs uint8 for windows above 5 px; downsample first to keep it fast.
    small = cv2.resize(gray, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA)
    med = cv2.medianBlur(small, max(3, (k // 2) | 1))
    full = cv2.resize(med, (gray.shape[1], gray.shape[0]), interpolation=cv2.INTER_LINEAR)
    return BackgroundModel(np.asarray(full, dtype=np.float32), float(noise_sigma), 0)


def update_background(
    bg: BackgroundModel,
    gray: U8Array,
    alpha: float,
    keep_boxes: tuple[BoxXYXY, ...] = (),
) -> BackgroundModel:
    """Running average bg <- (1 - alpha) bg + alpha * gray, except inside keep_boxes.

    alpha: weight of the new frame (0..1). keep_boxes: (x0, y0, x1, y1) pixel boxes whose
    background is frozen (the target). Returns a new model; bg is not modified.
    """
    new: F32Array = np.asarray(
        cv2.addWeighted(bg.mean, 1.0 - alpha, gray.astype(np.float32), alpha, 0.0),
        dtype=np.float32,
    )
    for x0, y0, x1, y1 in keep_boxes:
        new[y0:y1, x0:x1] = bg.mean[y0:y1, x0:x1]
    return BackgroundModel(new, bg.noise_sigma, 0)


def with_noise(bg: BackgroundModel, measured_sigma: float, weight: float) -> BackgroundModel:
    """Blend a new noise measurement into the model (exponential smoothing with weight)."""
    sigma = (1.0 - weight) * bg.noise_sigma + weight * measured_sigma
    return BackgroundModel(bg.mean, float(sigma), bg.frames_since_update + 1)
