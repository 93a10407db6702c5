"""Bilinear sampling of a difference image on a grid aligned with the wing (paper B section
2.1: the sub-pixel tip and fuselage measurements read the grey levels between pixels)."""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from service.vision.background import F32Array

FloatArray = npt.NDArray[np.float64]


def sample_grid(
    diff: F32Array, origin_xy: tuple[int, int], grid_uv: FloatArray
) -> npt.NDArray[np.float32]:
    """Bilinear samples of diff (a window whose top-left pixel is origin_xy in the frame) at
    (..., 2) frame pixel positions; positions outside the window read 0."""
    ox, oy = origin_xy
    mx = (grid_uv[..., 0] - ox).astype(np.float32)
    my = (grid_uv[..., 1] - oy).astype(np.float32)
    out = cv2.remap(diff, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
    return np.asarray(out, dtype=np.float32)
