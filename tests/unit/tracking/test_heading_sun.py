"""The span model's tip chord from the lighting of the near tip's side face."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from calibration.camera_file import CameraIntrinsics
from service.geometry.wingspan_range import fix_from_measurement
from service.pipeline import ChainConfig, _with_chord
from service.tracking.filter import FilterTrack
from service.tracking.heading import (
    TIP_FAR_SEEN,
    TIP_NEAR_SHADED,
    TIP_NEAR_SUN_SLOPE,
    heading_correction,
    near_tip_sun_cos,
    seen_chord_fraction,
    wing_direction_cam,
)
from service.tracking.output import TrackStatus, WingspanMeasurement

B_M = 8.5
CAM = CameraIntrinsics.from_fov(1280, 720, 20.0)


def _unit(v: list[float]) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64)
    return a / np.linalg.norm(a)


def _near_outward(pos: np.ndarray, vel: np.ndarray) -> np.ndarray:
    """Independent geometry: the unit vector along the wing out of the tip nearer the camera."""
    d = wing_direction_cam(vel)
    assert d is not None
    right, left = pos + 0.5 * B_M * d, pos - 0.5 * B_M * d
    near, far = (right, left) if np.linalg.norm(right) < np.linalg.norm(left) else (left, right)
    return _unit(list(near - far))


def test_shaded_side_face_shows_its_fraction_and_the_sun_fades_it_linearly() -> None:
    shaded = seen_chord_fraction(-0.6)
    assert shaded == pytest.approx(0.5 * (TIP_FAR_SEEN + TIP_NEAR_SHADED))
    assert seen_chord_fraction(0.0) == pytest.approx(shaded)
    lit = [seen_chord_fraction(c) for c in (0.2, 0.4, 0.8)]
    steps = np.diff([shaded, *lit]) / np.diff([0.0, 0.2, 0.4, 0.8])
    assert np.allclose(steps, -0.5 * TIP_NEAR_SUN_SLOPE)
    # A white aircraft's sunlit near tip reads short of its mid-chord point: together the
    # two corners then hold far less than the shaded case's chord.
    assert seen_chord_fraction(0.75) < 0.5 * shaded


@pytest.mark.parametrize("vx", [-4.0, -1.5, 1.5, 4.0])
@pytest.mark.parametrize(
    "sun", [[1.0, -0.6, 0.3], [-1.0, -0.6, 0.3], [0.2, -0.9, -0.4]], ids=["right", "left", "front"]
)
def test_sun_cosine_is_that_of_the_near_tips_side_face(vx: float, sun: list[float]) -> None:
    # An approach yawed by a sideways velocity: the track's psi, and independently the
    # wing from the velocity, its near tip by distance.
    pos = np.array([6.0, -9.0, 250.0])
    vel = np.array([vx, 1.0, -30.0])
    corr = heading_correction(pos, vel, np.eye(3) * 1e-4)
    assert corr is not None
    s = _unit(sun)
    got = near_tip_sun_cos(pos, corr.yaw_rel_los_rad, s)
    assert got is not None
    assert got == pytest.approx(float(_near_outward(pos, vel) @ s), abs=2e-3)
    # sun_cam need not be a unit vector
    assert near_tip_sun_cos(pos, corr.yaw_rel_los_rad, 3.0 * s) == pytest.approx(got, abs=1e-12)


def test_the_sign_of_the_yaw_picks_the_near_tip() -> None:
    pos = np.array([6.0, -9.0, 250.0])
    # Facing the camera, the aircraft's right wing is on the image's left (camera -x): a
    # sun at camera +x lights the side face of the left tip, the near one when psi > 0.
    sun = _unit([1.0, 0.0, -6.0 / 250.0])
    left_near = near_tip_sun_cos(pos, 0.1, sun)
    right_near = near_tip_sun_cos(pos, -0.1, sun)
    assert left_near is not None and right_near is not None
    assert left_near > 0.9 and right_near < -0.9


@pytest.mark.parametrize(
    ("pos", "psi", "up"),
    [
        ([6.0, -9.0, 250.0], 0.0, [0.0, -1.0, 0.0]),  # no yaw: no near tip
        ([6.0, -9.0, math.nan], 0.1, [0.0, -1.0, 0.0]),
        ([6.0, -9.0, 250.0], math.inf, [0.0, -1.0, 0.0]),
        ([0.0, -250.0, 0.0], 0.1, [0.0, -1.0, 0.0]),  # straight overhead
        ([6.0, -9.0, 250.0], 0.1, [0.0, 0.0, 0.0]),
    ],
    ids=["head-on", "nan", "inf-yaw", "overhead", "no-up"],
)
def test_none_when_the_near_tip_is_not_known(pos: list[float], psi: float, up: list[float]) -> None:
    got = near_tip_sun_cos(np.array(pos), psi, _unit([1.0, -0.5, 0.2]), up_cam=np.array(up))
    assert got is None


def _meas(span_px: float) -> WingspanMeasurement:
    tips = np.array([[640.0 - 0.5 * span_px, 360.0], [640.0 + 0.5 * span_px, 360.0]])
    return WingspanMeasurement(tips, span_px, 0.3, 0.9)


def _track(
    pos: np.ndarray,
    vel: np.ndarray,
    yaw: float | None,
    crab: float = 0.0,
    *,
    measured: bool = False,
    applied: float | None = None,
) -> FilterTrack:
    """A confirmed track whose velocity implies yaw; crab: the image's (measured or not),
    applied: the yaw the filter last applied (default: yaw, no crab applied)."""
    x = np.concatenate([pos, vel])
    return FilterTrack(
        x, np.eye(6), 0.0, TrackStatus.CONFIRMED, 9, 0, 0.0, geo_yaw_rad=yaw, crab_rad=crab,
        crab_sigma_rad=0.01 if measured else None,
        yaw_rel_los_rad=yaw if applied is None else applied,
    )  # fmt: skip


def test_chain_takes_the_chord_from_the_sun_when_it_knows_the_near_tip() -> None:
    meas = _meas(120.0)
    fix = fix_from_measurement(CAM, meas, B_M, 0.0)
    assert fix is not None
    pos = fix.pos_cam_m
    vel = np.array([-3.0, 0.5, -30.0])
    sun = _unit([1.0, -0.7, 0.4])
    base = ChainConfig(wingspan_m=B_M, tip_chord_m=0.9)
    lit = replace(base, sun_cam=(float(sun[0]), float(sun[1]), float(sun[2])))
    plain = _with_chord(fix, meas, _track(pos, vel, -0.1), base)
    assert plain.chord_ratio == pytest.approx(0.6 * 0.9 / B_M)
    assert plain.chord_blur_ratio > 0.0
    # The sun at camera +x lights the aircraft's left tip, the near one when psi > 0: the
    # lit side face lowers the seen chord below the constant (no fade then)...
    got = _with_chord(fix, meas, _track(pos, vel, 0.1), lit)
    cos = near_tip_sun_cos(pos, 0.1, sun)
    assert cos is not None and cos > 0.5
    want = seen_chord_fraction(cos)
    assert want < lit.tip_chord_seen
    assert got.chord_ratio == pytest.approx(max(want, 0.0) * 0.9 / B_M)
    assert got.sigma_chord_ratio == pytest.approx(lit.tip_chord_lit_sigma * 0.9 / B_M)
    assert got.chord_blur_ratio == 0.0  # no corner fade: the area method shows a small one
    sunny = got.chord_ratio
    # ... a shaded one keeps the constant (the shaded near tip's) and its fade
    shaded = _with_chord(fix, meas, _track(pos, vel, -0.1), lit)
    assert shaded.chord_ratio == pytest.approx(plain.chord_ratio)
    assert shaded.chord_blur_ratio == pytest.approx(plain.chord_blur_ratio)
    # The image's crab picks the near tip once measured beyond the filter's deadband (0.1
    # rad), if the filter applies a yaw of the same sign.
    crabbed = _track(pos, vel, -0.1, crab=0.3, measured=True, applied=0.2)
    at_sum = _with_chord(fix, meas, _track(pos, vel, 0.2), lit).chord_ratio
    assert _with_chord(fix, meas, crabbed, lit).chord_ratio == pytest.approx(at_sum)
    assert at_sum < plain.chord_ratio
    waiting = _track(pos, vel, -0.1, crab=0.3, measured=True)  # not applied yet
    assert _with_chord(fix, meas, waiting, lit).chord_ratio == pytest.approx(plain.chord_ratio)
    small = _track(pos, vel, 0.05, crab=-0.09, measured=True)  # inside the deadband
    at_geo = _with_chord(fix, meas, _track(pos, vel, 0.05), lit).chord_ratio
    assert _with_chord(fix, meas, small, lit).chord_ratio == pytest.approx(at_geo)
    assert at_geo < plain.chord_ratio
    unmeasured = _track(pos, vel, 0.1, crab=-0.3)
    assert _with_chord(fix, meas, unmeasured, lit).chord_ratio == pytest.approx(sunny)
    measured = _track(pos, vel, 0.1, crab=-0.3, measured=True)  # the other tip: shaded
    assert _with_chord(fix, meas, measured, lit).chord_ratio == pytest.approx(plain.chord_ratio)
    # without a track, a yaw the track applied, or while receding: the configured constant
    for track in (None, _track(pos, vel, None), _track(pos, -vel, -0.1)):
        assert _with_chord(fix, meas, track, lit).chord_ratio == pytest.approx(plain.chord_ratio)


@pytest.mark.parametrize(
    "kw",
    [
        {"sun_cam": (0.0, 0.0, 0.0)},
        {"sun_cam": (math.nan, 0.0, 1.0)},
        {"tip_near_sun_slope": 5.0},
        {"tip_chord_lit_sigma": -0.1},
    ],
)
def test_chain_config_rejects_a_bad_sun_or_fraction(kw: dict[str, object]) -> None:
    with pytest.raises(ValueError, match=next(iter(kw))):
        ChainConfig(wingspan_m=B_M, tip_chord_m=0.9, **kw)  # type: ignore[arg-type]
