"""The small-array statistics of the tip refinement agree with numpy's."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from service.vision.small_stats import line_fit, median_small

finite = st.floats(-1e6, 1e6, allow_nan=False)


@given(arrays(np.float64, st.integers(1, 40), elements=finite))
def test_median_small_is_numpys_median_bit_for_bit(a: np.ndarray) -> None:
    assert median_small(a) == float(np.median(a))


def test_median_small_of_nothing_or_nan_is_nan() -> None:
    assert math.isnan(median_small(np.array([])))
    assert math.isnan(median_small(np.array([1.0, math.nan, 2.0])))


@given(
    arrays(
        np.float64,
        st.integers(1, 40),
        elements=st.one_of(finite, st.sampled_from([math.inf, -math.inf, math.nan])),
    )
)
def test_median_small_is_numpys_median_with_infinities_and_nan(a: np.ndarray) -> None:
    # The chain's scatter tests take it on any residuals: +inf and -inf together too.
    got, ref = median_small(a), float(np.median(a))
    assert got == ref or (math.isnan(got) and math.isnan(ref))


@given(
    arrays(np.float64, st.integers(2, 30), elements=st.floats(-100, 100)),
    st.floats(-5, 5),
    st.floats(-50, 50),
)
def test_line_fit_agrees_with_polyfit(noise: np.ndarray, slope: float, icpt: float) -> None:
    x = np.arange(len(noise), dtype=np.float64) * 0.5 - 3.0
    y = slope * x + icpt + 0.01 * noise
    b, a = line_fit(x, y)
    b_ref, a_ref = np.polyfit(x, y, 1)
    assert b == pytest.approx(b_ref, abs=1e-9) and a == pytest.approx(a_ref, abs=1e-9)


def test_line_fit_without_spread_in_x_has_no_slope() -> None:
    b, a = line_fit(np.full(5, 2.0), np.arange(5.0))
    assert math.isnan(b) and a == 2.0
