"""service.evaluation.coverage: the independent samples behind a coverage figure."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from service.evaluation.coverage import (
    effective_samples,
    integrated_correlation_frames,
    wilson_interval,
)


def _ar1(n: int, phi: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    e = rng.normal(size=n)
    x = np.empty(n)
    x[0] = e[0]
    for i in range(1, n):
        x[i] = phi * x[i - 1] + math.sqrt(1.0 - phi * phi) * e[i]
    return x


def test_white_noise_is_about_one_sample_a_frame() -> None:
    x = np.random.default_rng(1).normal(size=3000)
    assert integrated_correlation_frames(x) == pytest.approx(1.0, abs=0.2)
    assert effective_samples(x) == pytest.approx(3000, rel=0.2)


def test_a_slow_error_counts_as_few_samples() -> None:
    # AR(1), phi 0.9: tau = (1 + phi) / (1 - phi) = 19; summed to rho < 0.05, ~18.
    x = _ar1(20000, 0.9, seed=2)
    assert 15.0 <= integrated_correlation_frames(x) <= 22.0
    assert 20000 / 22.0 <= effective_samples(x) <= 20000 / 15.0


def test_each_value_held_for_ten_frames_is_one_sample_in_ten() -> None:
    x = np.repeat(np.random.default_rng(3).normal(size=1000), 10)
    assert integrated_correlation_frames(x) == pytest.approx(10.0, rel=0.15)


def test_frames_without_a_sample_keep_the_lags_in_frames() -> None:
    x = _ar1(20000, 0.9, seed=4)
    gappy = x.copy()
    gappy[np.random.default_rng(5).random(x.size) < 0.3] = np.nan
    full = integrated_correlation_frames(x)
    assert integrated_correlation_frames(gappy) == pytest.approx(full, rel=0.2)
    assert effective_samples(gappy) == pytest.approx(0.7 * effective_samples(x), rel=0.25)


@pytest.mark.parametrize(
    "series", [[], [math.nan] * 5, [2.0], [3.0] * 50, [math.nan, 1.0, math.nan]]
)
def test_degenerate_series_count_each_sample_once(series: list[float]) -> None:
    n = sum(math.isfinite(v) for v in series)
    assert integrated_correlation_frames(series) == 1.0
    assert effective_samples(series) == float(n)


@given(st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32), max_size=200))
def test_any_series_gives_a_finite_count_within_its_samples(series: list[float]) -> None:
    with np.errstate(all="ignore"):
        tau = integrated_correlation_frames(series)
        n_eff = effective_samples(series)
    n = sum(math.isfinite(v) for v in series)
    assert math.isfinite(tau) and tau >= 1.0
    assert 0.0 <= n_eff <= n


def test_the_wilson_interval_of_known_shares() -> None:
    lo, hi = wilson_interval(0.5, 100)
    assert lo == pytest.approx(0.4038, abs=1e-3) and hi == pytest.approx(0.5962, abs=1e-3)
    # All 7 inside: the lower end is n / (n + z^2).
    lo, hi = wilson_interval(1.0, 7)
    assert lo == pytest.approx(7 / (7 + 1.96**2), abs=1e-9) and hi == 1.0


@pytest.mark.parametrize("share, n", [(0.95, 0.0), (0.95, -3.0), (math.nan, 10.0)])
def test_no_samples_or_no_share_says_nothing(share: float, n: float) -> None:
    assert wilson_interval(share, n) == (0.0, 1.0)


@given(st.floats(0.0, 1.0), st.floats(0.01, 1e6))
def test_the_interval_holds_the_share(share: float, n: float) -> None:
    lo, hi = wilson_interval(share, n)
    assert 0.0 <= lo <= share + 1e-12 and share - 1e-12 <= hi <= 1.0
