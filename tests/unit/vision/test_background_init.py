"""The first background with objects erased (init_background_objects) and the aircraft-shaped
selective update (aircraft_region, keep_region), on synthetic frames built in code."""

import numpy as np
import pytest

from calibration.camera_file import CameraIntrinsics
from service.frame import Frame
from service.geometry.wingspan_range import project_wing_tips
from service.pipeline import ChainConfig, initial_state, step
from service.vision.aircraft_region import aircraft_region, keep_region
from service.vision.background import BackgroundModel, update_background
from service.vision.sky_objects import init_background_objects
from tests.unit.vision.synthetic import coverage_image, sky_with_aircraft

CAM = CameraIntrinsics.from_fov(1280, 720, 20.0)
B = 8.5


def _scene(pos: np.ndarray | None, seed: int = 1) -> np.ndarray:
    """Sky with the aircraft, a textured tree line across the whole width (rows 430-470) and
    plain asphalt below it with a bright runway marking."""
    rng = np.random.default_rng(seed)
    img = sky_with_aircraft(CAM, pos, B, rng=rng, noise_sigma=0.8).astype(np.float32)
    img[430:470] = 60.0 + rng.normal(0.0, 18.0, (40, 1280))
    img[470:] = 80.0 + rng.normal(0.0, 0.8, (250, 1280))
    img[600:606, 700:790] = 210.0
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("range_m", [150.0, 600.0, 2000.0], ids=["150m", "600m", "2km"])
def test_aircraft_of_any_size_is_erased(range_m: float) -> None:
    pos = np.array([-10.0, -25.0 * range_m / 600.0, range_m])
    frame = _scene(pos)
    cov = coverage_image(CAM, pos, B)
    bg = init_background_objects(frame)
    diff = frame.astype(np.float32) - bg.mean
    # The whole silhouette (fuselage 27 px and wing 6 px thick at 150 m) stands out of the
    # background by its contrast times its coverage (sky ~170, aircraft 90).
    near = cov > 0.05
    erased = float((-diff[near]).sum()) / float(80.0 * cov[near].sum())
    assert erased > 0.85


def test_ground_marking_and_trees_are_kept() -> None:
    frame = _scene(np.array([-10.0, -25.0, 600.0]))
    bg = init_background_objects(frame)
    same = bg.mean == frame.astype(np.float32)
    assert same[600:606, 700:790].all()  # the marking stands in plain asphalt, below the horizon
    assert same[430:720].all()  # tree line and ground untouched


def test_cold_start_at_close_range_measures_the_span() -> None:
    """The chain started with a large aircraft already in view, hardly moving (a close-range
    cold start): the very first frames measure it."""
    rng = np.random.default_rng(4)
    state = initial_state(CAM, ChainConfig(wingspan_m=B))
    errs = []
    for i in range(6):
        t = i / 30.0
        pos = np.array([-6.0, -20.0, 250.0 - 30.0 * t])
        img = sky_with_aircraft(CAM, pos, B, rng=rng, noise_sigma=1.0)
        state, out = step(state, Frame(img, t, i))
        true = project_wing_tips(CAM, pos, B, 0.0)
        assert out.measurement is not None, f"frame {i}: no measurement"
        errs.append(out.measurement.span_px - float(np.linalg.norm(true[1] - true[0])))
    assert max(abs(e) for e in errs) < 0.6


def test_aircraft_region_shape() -> None:
    box = (0, 0, 400, 300)
    centre, span = np.array([200.0, 150.0]), 200.0
    region = aircraft_region(box, centre, np.array([1.0, 0.0]), span)
    assert region.shape == (300, 400)
    assert region[150, 200 + 99]  # on the wing, near the right tip
    assert not region[150, 200 + 100 + 10]  # beyond the tip (skirt 3 px)
    assert region[150 - 60, 200]  # the fin, above the fuselage
    assert not region[150 - 30, 200 + 60]  # above the wing, away from the body


def test_keep_region_keeps_the_aircraft_and_heals_a_ghost() -> None:
    h, w = 120, 200
    old_mean = np.full((h, w), 170.0, np.float32)
    old_mean[60:64, 20:30] = 150.0  # a ghost: the aircraft absorbed where it no longer is
    old = BackgroundModel(old_mean, 1.0, 0, None)
    frame = np.full((h, w), 170, np.uint8)
    frame[58:62, 60:140] = 90  # the (dark) wing now
    new = update_background(old, frame, 0.5)
    region = aircraft_region((0, 0, w, h), np.array([100.0, 60.0]), np.array([1.0, 0.0]), 160.0)
    kept = keep_region(new, old, frame, (0, 0, w, h), region)
    assert np.allclose(kept.mean[58:62, 60:140], 170.0)  # not absorbed
    assert np.allclose(kept.mean[60:64, 20:30], 160.0)  # the ghost blends towards the sky
    assert np.allclose(kept.mean[:20], new.mean[:20])  # outside the region: the plain update


def test_keep_region_lets_a_stale_level_past_the_tip_heal() -> None:
    # Session 12: cloud drifted behind the aircraft while it covered these pixels, so the old
    # background there is 6 grey levels brighter than the sky now, the aircraft's own sign
    # (a dark aircraft). The wing itself differs by 80. The stale level is above the 3 grey
    # levels of noise, but far below the aircraft's contrast: it is blended like the sky.
    h, w = 120, 200
    old_mean = np.full((h, w), 170.0, np.float32)
    old_mean[58:62, 18:21] = 176.0  # stale, 1-3 px past the left tip (u = 20.5), in the region
    old = BackgroundModel(old_mean, 1.0, 0, None)
    frame = np.full((h, w), 170, np.uint8)
    frame[58:62, 21:180] = 90  # the (dark) wing now, tips at u = 20.5 and 179.5
    new = update_background(old, frame, 0.5)
    region = aircraft_region((0, 0, w, h), np.array([100.0, 60.0]), np.array([1.0, 0.0]), 159.0)
    assert region[58:62, 18].all()  # the stale pixels lie inside the region
    kept = keep_region(new, old, frame, (0, 0, w, h), region)
    assert np.allclose(kept.mean[58:62, 24:177], 170.0)  # the wing is not absorbed
    # u = 18 is beyond the wing's own skirt (KEEP_SKIRT_PX): it follows the update.
    assert np.allclose(kept.mean[58:62, 18], 173.0)  # the stale level blends towards the sky
