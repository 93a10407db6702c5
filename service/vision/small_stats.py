"""Statistics of the few samples a tip measurement reads (paper B section 2.1, step 3).

The sub-pixel tip refinement takes dozens of medians and line fits of 5-20 samples per frame;
numpy's general routines cost ~10 us per call at that size, mostly call overhead. These give
the same results for such short 1-D arrays at a fraction of the cost.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


def median_small(values: FloatArray) -> float:
    """np.median of a short 1-D array, bit for bit (NaN when it holds a NaN or is empty)."""
    v = sorted(values.tolist())
    n = len(v)
    if n == 0 or _has_nan(v):
        return math.nan
    k = n // 2
    return float(v[k]) if n % 2 else (v[k - 1] + v[k]) / 2.0


def _has_nan(v: list[float]) -> bool:
    """Whether the floats v hold a NaN (fsum is NaN then; it refuses +inf with -inf, where
    the middle values, like numpy's, may still be NaN-free or their mean NaN)."""
    try:
        return math.isnan(math.fsum(v))
    except ValueError:  # -inf + inf
        return any(math.isnan(x) for x in v)


def line_fit(x: FloatArray, y: FloatArray) -> tuple[float, float]:
    """(slope, intercept) of the least-squares line y = slope x + intercept through (x, y),
    1-D arrays of the same length >= 2 with x not all equal (NaN slope otherwise).

    The sums of products are numpy's pairwise sums of the products, not ``dx @ dy``: the
    BLAS behind ``@`` picks its kernel by the CPU (with or without fused multiply-adds), and
    the compiled refinement (service.vision.tip_kernels) must give the same bits anywhere."""
    xm = float(x.mean())
    ym = float(y.mean())
    dx = x - xm
    sxx = float((dx * dx).sum())
    if not sxx > 0:
        return math.nan, ym
    slope = float((dx * (y - ym)).sum()) / sxx
    return slope, ym - slope * xm
