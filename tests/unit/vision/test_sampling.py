"""sample_grid: bilinear samples of a window at frame positions; the two-channel map it
hands cv2.remap gives the same samples, bit for bit, as two one-channel maps. steps /
between: the cached sample axes and the stretches of them a mask would select."""

import math

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from service.vision.sampling import between, sample_grid, steps

STEP = 0.5


def _two_maps(diff: np.ndarray, origin_xy: tuple[int, int], grid: np.ndarray) -> np.ndarray:
    """The reference: x and y maps separately (float64 positions minus the origin)."""
    mx = (grid[..., 0] - origin_xy[0]).astype(np.float32)
    my = (grid[..., 1] - origin_xy[1]).astype(np.float32)
    return np.asarray(
        cv2.remap(diff, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
    )


def test_samples_equal_the_two_map_reference_bit_for_bit() -> None:
    rng = np.random.default_rng(3)
    diff = rng.normal(0.0, 12.0, (70, 110)).astype(np.float32)
    for k in range(400):
        shape = (int(rng.integers(1, 40)), int(rng.integers(1, 40)))
        grid = rng.uniform(-15.0, 140.0, (*shape, 2))
        if k % 2:
            grid = np.round(grid * 2.0) / 2.0  # half-pixel steps, as the tip grids use
        origin = (int(rng.integers(-10, 40)), int(rng.integers(-10, 40)))
        got = sample_grid(diff, origin, grid)
        assert got.dtype == np.float32 and got.shape == shape
        assert np.array_equal(got, _two_maps(diff, origin, grid))


@pytest.mark.parametrize(
    ("uv", "expected"),
    [((12.0, 21.0), 22.0), ((12.5, 21.0), 22.5), ((12.0, 21.5), 32.0), ((-30.0, 0.0), 0.0)],
    ids=["pixel", "half-right", "half-down", "outside"],
)
def test_bilinear_values_at_known_positions(uv: tuple[float, float], expected: float) -> None:
    # diff = u + 20 v in window coordinates; the window's top-left pixel is (10, 20).
    vv, uu = np.mgrid[0:8, 0:9].astype(np.float32)
    diff = (uu + 20.0 * vv).astype(np.float32)
    grid = np.array([[uv]], dtype=np.float64)  # (1, 1, 2)
    assert sample_grid(diff, (10, 20), grid)[0, 0] == pytest.approx(expected, abs=1e-3)
    # a flat (n, 2) grid takes the two-map path: the same value
    assert sample_grid(diff, (10, 20), grid[0])[0] == pytest.approx(expected, abs=1e-3)


@given(
    st.integers(-40, 0),
    st.floats(-50.0, 50.0, allow_nan=False),
    st.floats(-50.0, 50.0, allow_nan=False),
    st.booleans(),
)
def test_between_selects_what_the_mask_selects(
    start: int, lo: float, hi: float, hi_closed: bool
) -> None:
    a, values = steps(start, 3.0 + STEP / 2, STEP)
    assert np.array_equal(a, np.arange(start, 3.0 + STEP / 2, STEP, dtype=np.float64))
    assert values == tuple(a.tolist())
    mask = (a >= lo) & ((a <= hi) if hi_closed else (a < hi))
    i0, i1 = between(values, lo, hi, hi_closed=hi_closed)
    assert np.array_equal(a[i0:i1], a[mask])


@pytest.mark.parametrize(
    ("lo", "hi"),
    [(math.nan, 1.0), (0.0, math.nan), (-math.inf, -3.0), (-2.0 - 1e-9, math.inf)],
    ids=["nan-lo", "nan-hi", "open-below", "open-above"],
)
def test_between_with_nan_or_infinite_bounds(lo: float, hi: float) -> None:
    a, values = steps(-8, 3.25, STEP)
    i0, i1 = between(values, lo, hi)
    assert np.array_equal(a[i0:i1], a[(a >= lo) & (a <= hi)])


def test_steps_are_read_only() -> None:
    a, _ = steps(-4, 3.25, STEP)
    with pytest.raises(ValueError, match="read-only"):
        a[0] = 1.0
