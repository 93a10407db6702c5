"""The steady-tips rule of `valid` (service.pipeline._steady_tips): a tip latched on
something that stays put in the image while the aircraft moves makes the fuselage drift
between the tips; a rigid aircraft's fuselage holds its place. And the per-frame refusal of
a span whose fuselage offset jumps from the recent ones (service.pipeline._offset_jumped),
and the fuselage's offset limit without a crab (_fuselage_offset_limit)."""

import dataclasses

import numpy as np

from calibration.camera_file import CameraIntrinsics
from service.pipeline import (
    ChainConfig,
    _fuselage_offset_limit,
    _offset_jumped,
    _recent_offsets,
    _steady_tips,
    initial_state,
)
from service.tracking.filter import FilterTrack
from service.tracking.heading import ImageYaw
from service.tracking.output import TrackStatus, WingspanMeasurement

CFG = ChainConfig(wingspan_m=8.5)
FPS = 30.0


Offsets = tuple[tuple[float, float, float], ...]


def _offsets(
    rate_per_s: float, noise: float, n: int = 30, seed: int = 0, span_px: float = 15.0
) -> Offsets:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FPS
    v = 0.01 + rate_per_s * t + rng.normal(0.0, noise, n)
    return tuple((a, b, span_px) for a, b in zip(t.tolist(), v.tolist(), strict=True))


def test_a_still_fuselage_is_steady() -> None:
    # Per-frame scatter of a far aircraft (0.5 px on a 15 px span) and a slow yaw change on
    # a near one (0.4 px on 80 px).
    assert _steady_tips(_offsets(0.0, 0.03), CFG)
    assert _steady_tips(_offsets(0.01, 0.005, span_px=80.0), CFG)


def test_a_latched_tip_is_not() -> None:
    # The departure at ~400 m on lossless video: the left tip stuck while the right one
    # moved, the offset went 0.0 -> 0.076 in 24 frames (0.095 of the span per second).
    assert not _steady_tips(_offsets(0.095, 0.003, span_px=88.0), CFG)
    assert not _steady_tips(_offsets(-0.06, 0.003, span_px=88.0), CFG)


def test_a_jumping_tip_is_not() -> None:
    # The same departure after a gap: offsets 0.09, -0.06, 0.03, 0.10 on a ~90 px span (the
    # left tip jumping by 7-14 px): no drift, but a scatter of several pixels.
    assert not _steady_tips(_offsets(0.0, 0.06, span_px=90.0), CFG)


def test_too_few_or_too_short_is_not_steady() -> None:
    assert not _steady_tips(_offsets(0.0, 0.0, n=CFG.offset_min_fixes - 1), CFG)
    # Enough offsets but all within a fifth of the window: no drift can be told yet.
    short = tuple((0.2 * CFG.offset_window_s * i / 20, 0.0, 15.0) for i in range(20))
    assert not _steady_tips(short, CFG)
    assert not _steady_tips((), CFG)
    # A fix after a gap: the window is full of old offsets, but the newer half holds one.
    gap = (*_offsets(0.0, 0.0, n=15), (0.95 * CFG.offset_window_s, 0.01, 15.0))
    assert not _steady_tips(gap, CFG)


def test_offsets_window_and_what_is_recorded() -> None:
    state = initial_state(CameraIntrinsics.from_fov(640, 360, 10.0), CFG)
    meas = WingspanMeasurement(np.zeros((2, 2)), 50.0, 0.5, 0.9, fuselage_offset_frac=0.02)
    hist: Offsets = ()
    for k in range(60):
        state = dataclasses.replace(state, tip_offsets=hist)
        hist = _recent_offsets(state, k / FPS, meas if k % 2 == 0 else None)
    # Only measured frames count, and none older than the window.
    assert all(v == 0.02 and s == 50.0 for _, v, s in hist)
    assert 59 / FPS - hist[0][0] <= CFG.offset_window_s
    kept = [k for k in range(0, 60, 2) if (59 - k) / FPS <= CFG.offset_window_s]
    assert [t for t, _, _ in hist] == [k / FPS for k in kept]
    no_offset = dataclasses.replace(meas, fuselage_offset_frac=None)
    assert _recent_offsets(dataclasses.replace(state, tip_offsets=()), 0.0, no_offset) == ()


def test_a_span_whose_fuselage_offset_jumps_is_refused() -> None:
    # The seed-1 departure on H.264 at ~240 m (130 px): the offset held at -1.2 +- 0.35 px,
    # then the left tip latched onto a held cloud edge 3.6 px past it: +1.0 px.
    span = 130.0
    hist = _offsets(0.0, 0.35 / span, span_px=span)
    hist = tuple((t, v - 1.2 / span - 0.01, s) for t, v, s in hist)
    assert not _offset_jumped(hist, -1.2 / span, span, CFG)
    assert not _offset_jumped(hist, -0.2 / span, span, CFG)  # 1 px: within the noise
    assert _offset_jumped(hist, 1.0 / span, span, CFG)
    assert _offset_jumped(hist, -4.0 / span, span, CFG)  # either way


def test_an_offset_jump_is_judged_against_the_span_and_needs_a_history() -> None:
    # Near the camera the offset moves by itself: 2 px of 240 are within 1 % of the span.
    near = tuple((t, 0.0, 240.0) for t, _, _ in _offsets(0.0, 0.0))
    assert not _offset_jumped(near, 2.0 / 240.0, 240.0, CFG)
    assert _offset_jumped(near, 3.0 / 240.0, 240.0, CFG)
    # Below offset_jump_min_span_px, or without offset_min_fixes offsets, nothing is refused.
    far = tuple((t, 0.0, 30.0) for t, _, _ in _offsets(0.0, 0.0))
    assert not _offset_jumped(far, 3.0 / 30.0, 30.0, CFG)
    assert not _offset_jumped(near[: CFG.offset_min_fixes - 1], 3.0 / 240.0, 240.0, CFG)
    off = dataclasses.replace(CFG, max_offset_jump_px=float("inf"))
    assert not _offset_jumped(near, 30.0 / 240.0, 240.0, off)


def test_the_fuselage_offset_limit_is_narrow_without_a_crab() -> None:
    # Session 15: one tip run onto a residue beside the wing puts the fuselage 0.04-0.09 of
    # the span off the tips' midpoint, a crab up to ~0.095 (the bench's 20 deg crab). With
    # the fin cue configured and no crab in sight the limit is the narrow level.
    cam = CameraIntrinsics.from_fov(1280, 720, 20.0)
    fin = dataclasses.replace(CFG, fin_arm_m=3.83)
    state = initial_state(cam, fin)
    assert _fuselage_offset_limit(state, 80.0, None) == fin.max_fuselage_offset_level
    small = ImageYaw(np.radians(5.0), 0.01, 1.0, 3)
    big = ImageYaw(np.radians(-20.0), 0.01, -9.0, 3)
    assert _fuselage_offset_limit(state, 80.0, small) == fin.max_fuselage_offset_level
    assert _fuselage_offset_limit(state, 80.0, big) == fin.max_fuselage_offset
    # The track's image crab counts too, when this frame shows no fin.
    crabbed = FilterTrack(np.zeros(6), np.eye(6), 0.0, TrackStatus.CONFIRMED, 9, 0, 0.0,
                          crab_rad=np.radians(18.0))  # fmt: skip
    assert (
        _fuselage_offset_limit(dataclasses.replace(state, track=crabbed), 80.0, None)
        == fin.max_fuselage_offset
    )
    # A far span (no fin cue there) keeps the wide limit.
    assert _fuselage_offset_limit(state, 30.0, None) == fin.max_fuselage_offset
    # Without the aircraft model no crab can be measured, so none is assumed: the narrow
    # limit (session 16: with the wide one the product's default let through 20 deg crabs
    # 2-4 % long and tips latched onto residue, 2.2 x and 10.6 x their protection level).
    plain = initial_state(cam, CFG)
    assert CFG.fin_arm_m is None
    assert _fuselage_offset_limit(plain, 80.0, None) == CFG.max_fuselage_offset_level
    assert _fuselage_offset_limit(plain, 30.0, None) == CFG.max_fuselage_offset
