"""Background refresh (paper B section 2.1, step 1): the running average, the protected box,
the edge map; the model given is never modified."""

import cv2
import numpy as np
import pytest

from service.vision.background import (
    BackgroundModel,
    coons_fill,
    edge_in,
    gradient_magnitude,
    hypot32,
    update_background,
    with_edge,
)

H, W = 90, 160


def _model(seed: int = 0) -> tuple[BackgroundModel, np.ndarray]:
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:H, 0:W]
    mean = (120.0 + 0.3 * xx + 20.0 * (yy > 60) + rng.normal(0, 1, (H, W))).astype(np.float32)
    gray = np.clip(mean + rng.normal(0, 3, (H, W)), 0, 255).astype(np.uint8)
    return BackgroundModel(mean, 1.5, 3, gradient_magnitude(mean)), gray


def _reference_edge(mean: np.ndarray) -> np.ndarray:
    """|Sobel| / 8 by hand (replicated reflect-101 border), then the 3x3 maximum."""
    p = np.pad(mean.astype(np.float64), 1, mode="reflect")
    gx = (p[:-2, 2:] - p[:-2, :-2]) + 2 * (p[1:-1, 2:] - p[1:-1, :-2]) + (p[2:, 2:] - p[2:, :-2])
    gy = (p[2:, :-2] - p[:-2, :-2]) + 2 * (p[2:, 1:-1] - p[:-2, 1:-1]) + (p[2:, 2:] - p[:-2, 2:])
    mag = np.hypot(gx, gy) / 8.0
    q = np.pad(mag, 1, mode="constant", constant_values=-np.inf)
    return np.asarray(np.max([q[i : i + H, j : j + W] for i in range(3) for j in range(3)], axis=0))


def test_edge_is_the_dilated_sobel_magnitude() -> None:
    bg, _ = _model()
    np.testing.assert_allclose(gradient_magnitude(bg.mean), _reference_edge(bg.mean), atol=1e-4)


@pytest.mark.parametrize("alpha", [0.0, 0.13, 1.0])
def test_running_average_outside_the_box_and_coons_inside(alpha: float) -> None:
    bg, gray = _model(1)
    mean0, edge0 = bg.mean.copy(), bg.edge.copy() if bg.edge is not None else None
    box = (40, 20, 75, 50)
    new = update_background(bg, gray, alpha, (box,))
    blend = (1.0 - alpha) * mean0.astype(np.float64) + alpha * gray
    outside = np.ones((H, W), bool)
    outside[20:50, 40:75] = False
    np.testing.assert_allclose(new.mean[outside], blend[outside], atol=1e-3)
    inside = coons_fill(blend[20:50, 40:75].astype(np.float32))
    np.testing.assert_allclose(new.mean[20:50, 40:75], inside, atol=1e-3)
    # The edge map is taken when needed, from the new mean.
    np.testing.assert_allclose(edge_in(new, (0, 0, W, H)), _reference_edge(new.mean), atol=1e-4)
    assert new.frames_since_update == 0 and new.noise_sigma == bg.noise_sigma
    assert np.array_equal(bg.mean, mean0) and edge0 is not None
    assert bg.edge is not None and np.array_equal(bg.edge, edge0)


def test_freeze_keeps_the_old_background_in_the_box() -> None:
    bg, gray = _model(2)
    new = update_background(bg, gray, 0.5, ((10, 10, 30, 25),), fill="freeze")
    assert np.array_equal(new.mean[10:25, 10:30], bg.mean[10:25, 10:30])
    assert not np.array_equal(new.mean[30:, 30:], bg.mean[30:, 30:])


@pytest.mark.parametrize(
    "box",
    [(40, 20, 75, 50), (0, 0, 12, 9), (150, 80, 160, 90), (0, 30, 160, 31), (1, 1, 3, 3)],
    ids=["inside", "top-left", "bottom-right", "one-row", "tiny"],
)
def test_edge_of_a_window_equals_the_whole_maps_crop(box: tuple[int, int, int, int]) -> None:
    # A gated frame takes the edge map only in its window: it must be the same values as
    # the whole frame's map there, at the frame's border too.
    bg, _ = _model(3)
    lazy = BackgroundModel(bg.mean, bg.noise_sigma, 0, None)
    x0, y0, x1, y1 = box
    whole = gradient_magnitude(bg.mean)
    assert np.array_equal(edge_in(lazy, box), whole[y0:y1, x0:x1])
    assert np.array_equal(edge_in(bg, box), whole[y0:y1, x0:x1])
    full = with_edge(lazy)
    assert full.edge is not None and np.array_equal(full.edge, whole)
    assert lazy.edge is None and with_edge(full) is full


def _misaligned(a: np.ndarray, offset_bytes: int) -> np.ndarray:
    """A copy of a whose buffer starts offset_bytes past a 64-byte boundary."""
    buf = np.zeros(a.nbytes + 128, np.uint8)
    start = (-buf.ctypes.data) % 64 + offset_bytes
    out = buf[start : start + a.nbytes].view(a.dtype).reshape(a.shape)
    out[...] = a
    return out


@pytest.mark.parametrize("in_place", [False, True])
def test_hypot32_is_bit_identical_whatever_the_alignment_and_threads(in_place: bool) -> None:
    # cv2.magnitude on these arrays differs in the last bit at a pixel when its inputs start
    # 4, 12 or 32 bytes past a 64-byte boundary, or with one thread instead of several (its
    # stripes' scalar tails): the same frames gave different track CSVs from run to run.
    rng = np.random.default_rng(0)
    gx = rng.normal(0, 10, (720, 1280)).astype(np.float32)
    gy = rng.normal(0, 10, (720, 1280)).astype(np.float32)
    ref = hypot32(_misaligned(gx, 0), _misaligned(gy, 0))
    np.testing.assert_allclose(ref, np.hypot(gx, gy), rtol=2e-7)
    threads = cv2.getNumThreads()
    try:
        for n in (1, threads):
            cv2.setNumThreads(n)
            for off in (0, 4, 8, 12, 16, 32, 36):
                got = hypot32(_misaligned(gx, off), _misaligned(gy, off), in_place=in_place)
                assert np.array_equal(got, ref)
    finally:
        cv2.setNumThreads(threads)
