"""Sub-pixel wing tips and range on an anti-aliased silhouette of known span and position."""

import numpy as np
import pytest

from calibration.camera_file import CameraIntrinsics
from service.geometry.wingspan_range import fix_from_measurement, project_wing_tips
from service.tracking.output import WingspanMeasurement
from service.vision.foreground import difference, foreground_mask
from service.vision.target import find_candidates, select_target
from service.vision.wingtips import measure_wingtips
from tests.unit.vision.synthetic import sky_with_aircraft

CAM = CameraIntrinsics.from_fov(1280, 720, 20.0)
B = 8.5


def _measure(
    pos: np.ndarray, *, noise: float, seed: int, bank_rad: float = 0.0, aircraft: float = 90.0
) -> WingspanMeasurement | None:
    rng = np.random.default_rng(seed)
    bg = sky_with_aircraft(CAM, None, B, rng=rng, noise_sigma=0.0).astype(np.float32)
    img = sky_with_aircraft(
        CAM, pos, B, rng=rng, noise_sigma=noise, bank_rad=bank_rad, aircraft=aircraft
    )
    diff = difference(img, bg)
    fg = foreground_mask(diff, max(noise, 0.5), 3.5, 3.0)
    cand = select_target(find_candidates(fg, 3, 9.0, 5), (5.0, 3000.0), None)
    assert cand is not None
    return measure_wingtips(diff, (0, 0), cand, max(noise, 0.5))


def _pos(range_m: float, x: float = 12.0, y: float = -8.0) -> np.ndarray:
    return np.array([x, y, np.sqrt(range_m**2 - x**2 - y**2)])


@pytest.mark.parametrize(
    ("bank_deg", "aircraft"),
    [(0.0, 90.0), (8.0, 90.0), (-15.0, 90.0), (0.0, 240.0)],
    ids=["level-dark", "bank8-dark", "bank-15-dark", "level-bright"],
)
def test_tips_sub_pixel_without_noise(bank_deg: float, aircraft: float) -> None:
    pos = _pos(300.0)
    m = _measure(pos, noise=0.0, seed=1, bank_rad=np.radians(bank_deg), aircraft=aircraft)
    assert m is not None
    true = project_wing_tips(CAM, pos, B, np.radians(bank_deg))
    assert np.abs(m.tips_uv - true).max() < 0.15
    assert m.span_px == pytest.approx(float(np.linalg.norm(true[1] - true[0])), abs=0.15)


def test_range_within_0p2_percent_at_300m_with_noise() -> None:
    errs = []
    for seed in range(8):
        pos = _pos(300.0, x=10.0 + 0.37 * seed, y=-6.0 + 0.23 * seed)
        m = _measure(pos, noise=1.5, seed=seed)
        assert m is not None
        fix = fix_from_measurement(CAM, m, B, 0.0)
        assert fix is not None
        errs.append(abs(fix.range_m - 300.0) / 300.0)
    assert max(errs) < 0.002


def test_sigma_span_reflects_noise() -> None:
    quiet = _measure(_pos(800.0), noise=0.5, seed=3)
    loud = _measure(_pos(800.0), noise=3.0, seed=3)
    assert quiet is not None and loud is not None
    assert loud.sigma_span_px > 1.5 * quiet.sigma_span_px
    assert quiet.quality > loud.quality


def test_no_plateau_gives_none() -> None:
    # A candidate with nothing under it in the difference image cannot be refined.
    pos = _pos(800.0)
    rng = np.random.default_rng(0)
    img = sky_with_aircraft(CAM, pos, B, rng=rng, noise_sigma=0.0)
    diff = difference(img, img.astype(np.float32) + 60.0)  # uniform: no edges anywhere
    bg = sky_with_aircraft(CAM, None, B, rng=rng, noise_sigma=0.0).astype(np.float32)
    fg = foreground_mask(difference(img, bg), 0.5, 3.5, 3.0)
    cand = select_target(find_candidates(fg, 3, 9.0, 5), (5.0, 3000.0), None)
    assert cand is not None
    flat = np.zeros_like(diff)
    assert measure_wingtips(flat, (0, 0), cand, 1.0) is None


@pytest.mark.parametrize("offset", [-0.8, 0.8])
def test_a_level_offset_in_the_difference_does_not_move_the_tips(offset: float) -> None:
    # Where the background lags drifting light it is off by a fraction of a grey level over
    # the whole tip region; summed across the wing and over the area window that would move
    # each edge by 0.1-0.2 px. refine_tip measures the level beside the wing and removes it.
    pos = _pos(600.0)
    rng = np.random.default_rng(4)
    bg = sky_with_aircraft(CAM, None, B, rng=rng, noise_sigma=0.0).astype(np.float32)
    img = sky_with_aircraft(CAM, pos, B, rng=rng, noise_sigma=0.0)
    diff = difference(img, bg)
    fg = foreground_mask(diff, 0.5, 3.5, 3.0)
    cand = select_target(find_candidates(fg, 3, 9.0, 5), (5.0, 3000.0), None)
    assert cand is not None
    clean = measure_wingtips(diff, (0, 0), cand, 0.5)
    shifted = measure_wingtips(diff + np.float32(offset), (0, 0), cand, 0.5)
    assert clean is not None and shifted is not None
    assert shifted.span_px == pytest.approx(clean.span_px, abs=0.03)
