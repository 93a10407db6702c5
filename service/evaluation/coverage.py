"""How many independent samples a 2-sigma coverage figure rests on, and its interval.

Issue 4 asks that the truth lie inside the reported 2 sigma in 90-98 % of the valid frames.
The track's errors are slow (a tip's sub-pixel phase against the codec's blocks, the
background held behind the aircraft: correlation times of 1-3 s, docs/core.md session 12),
so the valid frames of one run are far from independent samples of them: a run of ~600
valid frames holds only a handful, and its coverage is 1.00 for an honest sigma more often
than not. This module measures that from the run itself:

- `integrated_correlation_frames`: the integrated autocorrelation time tau = 1 + 2 sum rho_k
  of a per-frame series (the signed normalised error), in frames;
- `effective_samples`: n / tau, the number of independent samples the run's share rests on;
- `wilson_interval`: the score interval of a share over that many samples.

Pure functions on sequences or arrays of numbers (no I/O); NaN marks a frame without a sample.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

# rho_k is summed until it first falls below this (the initial positive part of the sequence).
RHO_CUTOFF = 0.05
# ... or until fewer than this many pairs of finite samples are k frames apart.
MIN_PAIRS = 30
MAX_LAG_FRAMES = 600


def integrated_correlation_frames(series: npt.ArrayLike, max_lag: int = MAX_LAG_FRAMES) -> float:
    """tau = 1 + 2 sum_k rho_k (frames) of the finite values of `series` in frame order.

    rho_k is the correlation of the samples k frames apart (pairs where both are finite,
    about the mean of all finite samples), summed over k = 1, 2, ... until it first falls
    below RHO_CUTOFF, fewer than MIN_PAIRS pairs remain, or k reaches max_lag. At least 1;
    exactly 1 for fewer than two finite samples or zero variance."""
    x = np.asarray(series, dtype=np.float64)
    ok = np.isfinite(x)
    n = int(ok.sum())
    if n < 2:
        return 1.0
    xc = np.where(ok, x - float(np.mean(x[ok])), 0.0)
    var = float(np.sum(xc[ok] ** 2)) / n
    if not var > 0.0:
        return 1.0
    tau = 1.0
    for lag in range(1, min(max_lag, len(x) - 1) + 1):
        both = ok[lag:] & ok[:-lag]
        pairs = int(both.sum())
        if pairs < MIN_PAIRS:
            break
        rho = float(np.sum(xc[lag:][both] * xc[:-lag][both])) / pairs / var
        if not rho >= RHO_CUTOFF:
            break
        tau += 2.0 * rho
    return tau


def effective_samples(series: npt.ArrayLike, max_lag: int = MAX_LAG_FRAMES) -> float:
    """The number of independent samples the finite values of `series` amount to: n / tau
    (`integrated_correlation_frames`); 0 for an empty series."""
    n = int(np.isfinite(np.asarray(series, dtype=np.float64)).sum())
    if n == 0:
        return 0.0
    return n / integrated_correlation_frames(series, max_lag)


def wilson_interval(share: float, n_samples: float, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval (z = 1.96: 95 %) of a share measured on n_samples
    independent samples (a real number: effective samples). (0, 1) when n_samples <= 0 or
    the share is not finite."""
    if not (n_samples > 0.0 and math.isfinite(share)):
        return 0.0, 1.0
    p = min(max(share, 0.0), 1.0)
    z2n = z * z / n_samples
    centre = (p + z2n / 2.0) / (1.0 + z2n)
    half = z * math.sqrt(p * (1.0 - p) / n_samples + z2n / (4.0 * n_samples)) / (1.0 + z2n)
    return max(centre - half, 0.0), min(centre + half, 1.0)
