"""The frozen-frame check (service.tracking.integrity.check_frame): an exact repeat is
frozen, any change at a sampled pixel is not, and the signature is the strided subsample."""

import numpy as np
import pytest

from service.tracking.integrity import FrameGuard, check_frame, frame_signature

SHAPES = [(720, 1280, 3), (1080, 1920, 3), (121, 160), (7, 11, 3), (5, 4), (3, 3), (2, 9, 3)]


def _image(shape: tuple[int, ...], seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, shape, dtype=np.uint8)


@pytest.mark.parametrize("shape", SHAPES, ids=str)
def test_signature_is_every_third_row_and_column(shape: tuple[int, ...]) -> None:
    img = _image(shape)
    h, w = shape[:2]
    small = h < 3 or w < 3
    expected = img if small else img[: h - h % 3, : w - w % 3][::3, ::3]
    head = bytes(str(img.shape), "ascii")
    assert frame_signature(img) == head + np.ascontiguousarray(expected).tobytes()


def test_a_view_gives_the_signature_of_its_copy() -> None:
    big = _image((300, 400, 3))
    view = big[10:250, 7:391]
    assert not view.flags["C_CONTIGUOUS"]
    assert frame_signature(view) == frame_signature(view.copy())


def test_repeat_is_frozen_and_a_sampled_change_is_not() -> None:
    img = _image((90, 120, 3))
    g1, frozen = check_frame(FrameGuard(), img)
    assert not frozen and g1.repeats == 0
    g2, frozen = check_frame(g1, img.copy())
    assert frozen and g2.repeats == 1
    g3, frozen = check_frame(g2, img.copy())
    assert frozen and g3.repeats == 2
    changed = img.copy()
    changed[33, 66, 1] ^= 1  # a sampled pixel (row and column multiples of 3), one channel
    g4, frozen = check_frame(g3, changed)
    assert not frozen and g4.repeats == 0
    assert g2.repeats == 1  # the guard given is never changed


def test_another_size_is_not_frozen() -> None:
    a = np.zeros((30, 40), np.uint8)
    g, _ = check_frame(FrameGuard(), a)
    _, frozen = check_frame(g, np.zeros((40, 30), np.uint8))
    assert not frozen
    _, frozen = check_frame(g, np.zeros((30, 40, 3), np.uint8))
    assert not frozen


def test_a_signature_taken_ahead_decides_as_the_image_itself() -> None:
    img = _image((90, 120))
    changed = img.copy()
    changed[33, 66] ^= 1
    guard = FrameGuard()
    for image in (img, img.copy(), changed, changed.copy()):
        ahead, frozen_ahead = check_frame(guard, image, frame_signature(image))
        here, frozen_here = check_frame(guard, image)
        assert (ahead, frozen_ahead) == (here, frozen_here)
        guard = here
    assert guard.repeats == 1
