"""A step of the camera's gain (service.vision.background.gain_ratio / with_gain, and the
chain's _follow_gain): measured from the whole frame, the background scaled to it, black
and garbage frames left alone."""

import math

import numpy as np
import pytest

from calibration.camera_file import CameraIntrinsics
from service.frame import Frame
from service.pipeline import ChainConfig, _follow_gain
from service.vision.background import BackgroundModel, gain_ratio, gradient_magnitude, with_gain

H, W = 360, 640
CAM = CameraIntrinsics.from_fov(W, H, 20.0)


def _sky(seed: int = 0) -> np.ndarray:
    """Textured sky over dark ground: clouds of +-30 grey levels on a 150-230 gradient."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:H, 0:W]
    sky = 150.0 + 80.0 * (1.0 - yy / H) + 30.0 * np.sin(xx / 23.0) * np.cos(yy / 17.0)
    sky[yy > 0.8 * H] = 60.0
    return np.asarray(sky + rng.normal(0, 1.0, (H, W)), dtype=np.float32)


def _frame(mean: np.ndarray, gain: float, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = mean * gain + rng.normal(0, 1.5, mean.shape)
    return np.asarray(np.clip(np.rint(img), 0, 255), dtype=np.uint8)


def _bg(mean: np.ndarray) -> BackgroundModel:
    return BackgroundModel(mean, 1.0, 2, gradient_magnitude(mean))


@pytest.mark.parametrize("gain", [0.7, 0.85, 1.0, 1.15, 1.3])
def test_ratio_is_the_gain_step(gain: float) -> None:
    # Clipped sky (230 * 1.3 > 255) and the dark ground do not bias it.
    mean = _sky()
    assert gain_ratio(_frame(mean, gain), _bg(mean)) == pytest.approx(gain, rel=0.005)


def test_ratio_reads_bgr_frames_too() -> None:
    mean = _sky()
    grey = _frame(mean, 1.2)
    bgr = np.repeat(grey[..., None], 3, axis=2)
    assert gain_ratio(bgr, _bg(mean)) == pytest.approx(gain_ratio(grey, _bg(mean)))


def test_black_or_saturated_frames_have_no_ratio() -> None:
    mean = _sky()
    assert math.isnan(gain_ratio(np.zeros((H, W), np.uint8), _bg(mean)))
    assert math.isnan(gain_ratio(np.full((H, W), 255, np.uint8), _bg(mean)))


def test_with_gain_scales_and_clips_the_mean_and_leaves_bg_alone() -> None:
    mean = _sky()
    bg = _bg(mean)
    before = bg.mean.copy()
    out = with_gain(bg, 1.25)
    assert out.mean == pytest.approx(np.minimum(mean * 1.25, 255.0), rel=1e-6)
    assert float(out.mean.max()) == 255.0  # the bright sky clips, as the camera's does
    # The edge maps are taken again from the new mean where they are read.
    assert out.edge is None and out.local_edge is None
    assert np.array_equal(bg.mean, before) and out.noise_sigma == bg.noise_sigma


def _at(image: np.ndarray) -> Frame:
    return Frame(seq=0, t_capture_s=0.0, image=image)


def test_follow_gain_only_on_a_step() -> None:
    mean = _sky()
    bg = _bg(mean)
    step = ChainConfig(wingspan_m=8.5).gain_step_frac
    # Within the step fraction (slow drift): the background itself, untouched.
    assert _follow_gain(bg, _at(_frame(mean, 1.0 + 0.5 * step)), step) is bg
    # A 20 % step: scaled, so the difference of the sky is back to noise.
    frame = _frame(mean, 0.8)
    out = _follow_gain(bg, _at(frame), step)
    diff = frame.astype(np.float32) - out.mean
    assert float(np.median(np.abs(diff))) < 2.0
    assert float(np.median(np.abs(frame.astype(np.float32) - bg.mean))) > 20.0
    # A step up on bright sky: the frame clips at 255 and so does the scaled background.
    bright = _frame(mean, 1.25)
    up = _follow_gain(bg, _at(bright), step)
    big = np.abs(bright.astype(np.float32) - up.mean) > 10.0
    assert float(np.mean(big)) < 0.001
    # A black frame (a dead camera) or a fall to 0.3 is no gain step: left alone.
    assert _follow_gain(bg, _at(np.zeros((H, W), np.uint8)), step) is bg
    assert _follow_gain(bg, _at(_frame(mean, 0.3)), step) is bg
