"""Bilinear sampling of a difference image on a grid aligned with the wing (paper B section
2.1: the sub-pixel tip and fuselage measurements read the grey levels between pixels)."""

from __future__ import annotations

import bisect
import functools
import math

import cv2
import numpy as np
import numpy.typing as npt

from service.vision.background import F32Array

FloatArray = npt.NDArray[np.float64]

# A (h, w, 2) grid is one two-channel map for cv2.remap (one conversion instead of two).
_GRID_NDIM = 3


def sample_grid(
    diff: F32Array, origin_xy: tuple[int, int], grid_uv: FloatArray
) -> npt.NDArray[np.float32]:
    """Bilinear samples of diff (a window whose top-left pixel is origin_xy in the frame) at
    (..., 2) frame pixel positions; positions outside the window read 0.

    A (h, w, 2) grid (every caller's) goes to cv2.remap as one (h, w) two-channel map, the
    same float32 positions as two one-channel maps (the same samples, bit for bit), in
    fewer passes: the tip refinement samples a dozen small grids per frame.
    """
    ox, oy = origin_xy
    if grid_uv.ndim == _GRID_NDIM and grid_uv.shape[0] > 0 and grid_uv.shape[1] > 0:
        # float64 positions minus the integer origin, then float32: as the two maps below.
        m = np.subtract(grid_uv, np.array([ox, oy], np.float64)).astype(np.float32)
        out = cv2.remap(diff, m, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                        borderValue=0.0)  # fmt: skip
        return np.asarray(out, dtype=np.float32)
    mx = (grid_uv[..., 0] - ox).astype(np.float32)
    my = (grid_uv[..., 1] - oy).astype(np.float32)
    out = cv2.remap(diff, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
    return np.asarray(out, dtype=np.float32)


@functools.lru_cache(maxsize=512)
def steps(start: float, stop: float, step: float) -> tuple[FloatArray, tuple[float, ...]]:
    """np.arange(start, stop, step) (float64), read-only and cached, with its values as a
    tuple of floats.

    The tip measurements build the same few sample axes (s along the wing, t across it)
    several times a frame; the tuple lets `between` find a stretch of them without a
    numpy call.
    """
    a = np.arange(start, stop, step, dtype=np.float64)
    a.setflags(write=False)
    return a, tuple(a.tolist())


def between(
    values: tuple[float, ...], lo: float, hi: float, *, hi_closed: bool = True
) -> tuple[int, int]:
    """(i0, i1) with values[i0:i1] the elements v of the ascending values with lo <= v <= hi
    (v < hi when not hi_closed): the same elements, in the same order, as the boolean mask
    (a >= lo) & (a <= hi) of their array a. (0, 0) when a bound is NaN (so is the mask)."""
    if math.isnan(lo) or math.isnan(hi):
        return 0, 0
    i0 = bisect.bisect_left(values, lo)
    i1 = bisect.bisect_right(values, hi) if hi_closed else bisect.bisect_left(values, hi)
    return i0, max(i0, i1)
