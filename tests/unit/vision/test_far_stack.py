"""service.vision.far_stack: the aligned mean of a far aircraft's difference images."""

from __future__ import annotations

import cv2
import numpy as np

from service.vision.far_stack import StackFrame, stack_aligned
from service.vision.line_tips import measure_line_tips


def _frame(cx: float, cy: float, span: float, seed: int, noise: float) -> np.ndarray:
    """(60, 100) difference: a -40 fuselage blob and a -5 wing of span `span` (level,
    anti-aliased ends by 8x supersampling), blurred, plus white noise."""
    k = 8
    h, w = 60 * k, 100 * k
    img = np.zeros((h, w), np.float32)
    yy, xx = np.mgrid[0:h, 0:w]
    u, v = (xx + 0.5) / k - 0.5, (yy + 0.5) / k - 0.5
    img[(np.abs(u - cx) <= span / 2) & (np.abs(v - cy) <= 0.4)] = -5.0 / 0.8
    img[(np.abs(u - cx) <= 1.5) & (np.abs(v - cy) <= 1.2)] = -40.0
    small = cv2.resize(img, (100, 60), interpolation=cv2.INTER_AREA)
    small = cv2.GaussianBlur(small, (0, 0), 0.6)
    rng = np.random.default_rng(seed)
    return (small + rng.normal(0.0, noise, small.shape)).astype(np.float32)


def test_stack_of_one_frame_is_the_frame_about_its_centre() -> None:
    d = _frame(50.0, 30.0, 15.0, 0, 0.0)
    st = stack_aligned([StackFrame(d, (0, 0), np.array([50.0, 30.0]), 15.0)], 20, 8)
    assert st is not None and st.shape == (17, 41)
    assert np.allclose(st, d[22:39, 30:71], atol=1e-4)


def test_alignment_and_scale() -> None:
    """Frames whose aircraft moves and grows stack onto the newest one's image."""
    frames = []
    for k in range(8):
        cx, cy, span = 40.0 + 1.3 * k, 28.0 + 0.4 * k, 14.0 * (1.0 + 0.01 * k)
        frames.append(StackFrame(_frame(cx, cy, span, k, 0.0), (0, 0), np.array([cx, cy]), span))
    st = stack_aligned(frames, 20, 8)
    last = stack_aligned(frames[-1:], 20, 8)
    assert st is not None and last is not None
    # The fuselage stays at the centre, the wing ends within the blur of the newest frame's.
    assert int(np.argmin(st[8])) in range(19, 22)
    assert float(np.abs(st - last).max()) < 4.0


def test_stack_lowers_the_noise_and_the_line_method_measures_it() -> None:
    span = 15.0
    frames = [
        StackFrame(_frame(50.0, 30.0, span, k, 2.0), (0, 0), np.array([50.0, 30.0]), span)
        for k in range(16)
    ]
    st = stack_aligned(frames, 22, 8)
    assert st is not None
    noise_one = float(np.std(frames[0].diff[:, :10]))
    noise_st = float(np.std(st[:, :3]))
    assert noise_st < 0.5 * noise_one
    # One frame at this noise (a wing of ~3.5 grey levels in 2 levels of noise) is not
    # measured; the stack of 16 is.
    axis = np.array([1.0, 0.0])
    assert (
        measure_line_tips(frames[0].diff, (0, 0), np.array([50.0, 30.0]), axis, span, 2.0) is None
    )
    meas = measure_line_tips(st, (0, 0), np.array([22.0, 8.0]), axis, span, 0.5)
    assert meas is not None
    assert abs(meas.span_px - span) < 1.5  # noiseless: +0.38 px (the method on this wing)


def test_unusable() -> None:
    d = _frame(50.0, 30.0, 15.0, 0, 0.0)
    assert stack_aligned([], 10, 5) is None
    assert stack_aligned([StackFrame(d, (0, 0), np.array([50.0, 30.0]), 0.0)], 10, 5) is None
    assert stack_aligned([StackFrame(d, (0, 0), np.array([50.0, 30.0]), 15.0)], 0, 5) is None
