"""median_by_sort gives np.median's value; robust_noise_sigma, which uses it, still follows
the noise it is given."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from service.vision import background, kernels
from service.vision.background import median_by_sort, robust_noise_sigma


@given(
    st.sampled_from([np.float32, np.float64]).flatmap(
        lambda dt: arrays(dt, st.integers(1, 300), elements=st.floats(-1e4, 1e4, width=32))
    )
)
def test_median_by_sort_is_numpys_median(a: np.ndarray) -> None:
    # Equal as numbers (a zero median may carry the other sign, see the docstring).
    assert median_by_sort(a) == float(np.median(a))


@pytest.mark.parametrize("n", [57_600, 57_601, 1_000, 999], ids=lambda n: f"n{n}")
def test_median_by_sort_on_difference_like_samples(n: int) -> None:
    # Compressed video: many exact zeros and repeated values, as robust_noise_sigma sees.
    rng = np.random.default_rng(n)
    a = np.round(rng.normal(0.0, 2.0, n) * 4.0).astype(np.float32) / np.float32(4.0)
    a[rng.random(n) < 0.4] = 0.0
    a2d = a[: n - n % 40].reshape(40, -1)[::2, ::3]  # a strided 2-D view
    assert median_by_sort(a) == float(np.median(a))
    assert median_by_sort(a2d) == float(np.median(a2d))


def test_median_by_sort_of_nothing_or_nan_is_nan() -> None:
    assert math.isnan(median_by_sort(np.array([], np.float32)))
    assert math.isnan(median_by_sort(np.array([1.0, math.nan, 2.0], np.float32)))


@pytest.mark.parametrize("sigma", [0.8, 2.0, 6.0])
def test_robust_noise_sigma_follows_the_noise(sigma: float) -> None:
    rng = np.random.default_rng(7)
    diff = rng.normal(0.3, sigma, (360, 640)).astype(np.float32)
    diff[100:110, 200:400] = 80.0  # an aircraft-sized outlier patch does not count
    assert robust_noise_sigma(diff) == pytest.approx(sigma, rel=0.05)


@settings(max_examples=200, deadline=None)
@given(
    shape=st.tuples(st.integers(1, 120), st.integers(1, 160)),
    seed=st.integers(0, 2**32 - 1),
    zeros=st.sampled_from([0.0, 0.4, 0.9]),
    step=st.integers(1, 4),
)
def test_robust_noise_sigma_the_same_from_either_median(
    shape: tuple[int, int], seed: int, zeros: float, step: int
) -> None:
    # numpy's sort (SIMD_SORT) and the kernels' radix select give the same medians, so the
    # same estimate, on difference-like samples (exact zeros, quarter-level steps).
    rng = np.random.default_rng(seed)
    diff = (np.round(rng.normal(0.0, 2.0, shape) * 4.0) / 4.0).astype(np.float32)
    diff[rng.random(shape) < zeros] = 0.0
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(background, "SIMD_SORT", True)
        by_sort = robust_noise_sigma(diff, step)
        mp.setattr(background, "SIMD_SORT", False)
        assert kernels.enabled()
        by_select = robust_noise_sigma(diff, step)
    assert by_sort == by_select
