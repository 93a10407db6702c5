"""The reported covariance's floors and the chain's validity rules on synthetic fix sequences
(service.pipeline: fix_scatter_frac, fix_bearing_scatter_rad, _range_floor_frac,
_bearing_floor_rad, _range_bias_frac, integrity_config, _jumped_across_gap,
chain_rules_reason)."""

import dataclasses
import math
from typing import Any, cast

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from calibration.camera_file import CameraIntrinsics
from service.pipeline import (
    ChainConfig,
    _bearing_floor_rad,
    _jumped_across_gap,
    _range_bias_frac,
    _range_floor_frac,
    chain_rules_reason,
    fix_bearing_scatter_rad,
    fix_scatter_frac,
    initial_state,
    integrity_config,
)
from service.tracking.output import TrackStatus
from service.tracking.tracker import TrackState

CAM = CameraIntrinsics.from_fov(1280, 720, 20.0)
CFG = ChainConfig(wingspan_m=8.5)
STATE = initial_state(CAM, CFG)
FPS = 30.0
SPEED_MPS = 35.0

Fixes = tuple[tuple[float, float, float, float], ...]


def _approach(
    range_m: float,
    n: int = 90,
    *,
    range_noise: float = 0.0,
    bearing_noise_rad: float = 0.0,
    range_bias: float = 0.0,
    seed: int = 0,
) -> Fixes:
    """n fixes at 30 fps of a straight approach at SPEED_MPS ending at range_m (camera frame,
    10 deg right of and 2 deg below the optical axis), with white relative range noise, a
    constant relative range bias and white direction noise."""
    rng = np.random.default_rng(seed)
    d = np.array([math.sin(math.radians(10.0)), math.sin(math.radians(2.0)), 1.0])
    d /= np.linalg.norm(d)
    t = np.arange(n) / FPS
    p_end = range_m * d
    pos = p_end[None, :] + np.outer((t[-1] - t) * SPEED_MPS, d)  # (n, 3): flying at the camera
    r = np.linalg.norm(pos, axis=1)
    u = pos / r[:, None]
    # Two directions across the line of sight for the bearing noise.
    h = np.cross([0.0, 1.0, 0.0], d)
    h /= np.linalg.norm(h)
    w = np.cross(d, h)
    across = rng.normal(0.0, bearing_noise_rad, (n, 2))
    u = u + across[:, :1] * h + across[:, 1:] * w
    u /= np.linalg.norm(u, axis=1)[:, None]
    r_meas = r * (1.0 + range_bias + rng.normal(0.0, range_noise, n))
    meas = u * r_meas[:, None]
    return tuple(
        (float(a), float(p[0]), float(p[1]), float(p[2])) for a, p in zip(t, meas, strict=True)
    )


def _track(range_m: float, sigma_m: float = 0.5, t_s: float = 3.0) -> TrackState:
    d = np.array([math.sin(math.radians(10.0)), math.sin(math.radians(2.0)), 1.0])
    d /= np.linalg.norm(d)
    x = np.concatenate([range_m * d, -SPEED_MPS * d])
    p = np.diag([sigma_m**2] * 3 + [1.0] * 3)
    return TrackState(x, p, t_s, TrackStatus.CONFIRMED, 100, 0, t_s)


def _span_px(range_m: float) -> float:
    return math.sqrt(CAM.fx * CAM.fy) * CFG.wingspan_m / range_m


@pytest.mark.parametrize("noise", [0.003, 0.01, 0.03], ids=["0.3%", "1%", "3%"])
def test_range_scatter_is_the_fixes_own_noise(noise: float) -> None:
    s = fix_scatter_frac(_approach(600.0, range_noise=noise), CFG.consistency_min_fixes)
    assert s is not None
    assert s == pytest.approx(noise, rel=0.25)


def test_a_constant_bias_does_not_show_in_the_scatter() -> None:
    # What the lower bound is for: a span short by the same fraction frame after frame.
    clean = fix_scatter_frac(_approach(600.0, range_noise=0.002), CFG.consistency_min_fixes)
    biased = fix_scatter_frac(
        _approach(600.0, range_noise=0.002, range_bias=0.05), CFG.consistency_min_fixes
    )
    assert clean is not None and biased is not None
    assert biased == pytest.approx(clean, rel=0.05)


def test_too_few_fixes_have_no_scatter() -> None:
    few = _approach(600.0, n=CFG.consistency_min_fixes - 1, range_noise=0.01)
    assert fix_scatter_frac(few, CFG.consistency_min_fixes) is None
    assert fix_bearing_scatter_rad(few, CFG.consistency_min_fixes) is None


def test_bearing_scatter_is_the_fixes_own_direction_noise() -> None:
    sigma = 0.5 / CAM.fx  # half a pixel
    s = fix_bearing_scatter_rad(
        _approach(600.0, range_noise=0.01, bearing_noise_rad=sigma), CFG.consistency_min_fixes
    )
    assert s is not None
    assert s == pytest.approx(sigma, rel=0.25)


def test_range_floor_follows_the_scatter() -> None:
    r = 600.0
    track = _track(r)
    var_f = (0.5 / r) ** 2
    for noise in (0.01, 0.03):
        f = _range_floor_frac(STATE, track, _approach(r, range_noise=noise))
        # The reported range 1-sigma, filter and floor together, is k times the scatter.
        total = math.sqrt(var_f + f * f)
        assert total == pytest.approx(CFG.scatter_floor_k * noise, rel=0.3)


def test_range_floor_never_below_its_bounds() -> None:
    r = 600.0
    quiet = _approach(r, range_noise=1e-5)
    assert _range_floor_frac(STATE, _track(r), quiet) == pytest.approx(
        CFG.min_span_floor_px / _span_px(r)
    )
    # Without enough fixes for a scatter: the mask method's measured floor.
    assert _range_floor_frac(STATE, _track(r), quiet[:3]) == pytest.approx(
        CFG.span_floor_px / _span_px(r)
    )
    # Far away (the line method), its measured span bias bounds the floor whatever the scatter.
    far = 2000.0
    assert _span_px(far) < CFG.line_span_px
    assert _range_floor_frac(STATE, _track(far), _approach(far, range_noise=1e-5)) == (
        pytest.approx(CFG.line_span_floor_px / _span_px(far))
    )


def test_a_track_off_its_own_fixes_reports_that_offset() -> None:
    # The fixes agree with each other (0.1 % scatter) but the track sits 2 % off their median
    # (it lags a change of their bias): the reported range sigma is at least that 2 %.
    r = 600.0
    fixes = _approach(r, range_noise=0.001)
    lagging = tuple((f[0], 0.02 + 0.001 * math.sin(f[0])) for f in fixes[-15:])
    agreeing = tuple((t, v - 0.02) for t, v in lagging)
    var_f = (0.5 / r) ** 2
    f = _range_floor_frac(STATE, _track(r), fixes, lagging)
    assert math.sqrt(var_f + f * f) == pytest.approx(CFG.residual_median_k * 0.02, rel=0.05)
    assert _range_floor_frac(STATE, _track(r), fixes, agreeing) == pytest.approx(
        CFG.min_span_floor_px / _span_px(r)
    )
    # Too few residuals for a median: not used.
    assert _range_floor_frac(STATE, _track(r), fixes, lagging[:3]) == pytest.approx(
        CFG.min_span_floor_px / _span_px(r)
    )


@pytest.mark.parametrize("med", [1e300, -1e300, math.inf, math.nan], ids=str)
def test_a_wild_residual_median_leaves_the_floor_finite(med: float) -> None:
    fixes = _approach(600.0, range_noise=0.001)
    residuals = tuple((f[0], med) for f in fixes[-15:])
    f = _range_floor_frac(STATE, _track(600.0), fixes, residuals)
    assert math.isfinite(f) and f >= CFG.min_span_floor_px / _span_px(600.0)


def test_bearing_floor_follows_the_scatter_above_the_mast_shake() -> None:
    r = 600.0
    bound = CFG.bearing_floor_px / CAM.fx
    assert _bearing_floor_rad(STATE, _track(r), _approach(r)) == pytest.approx(bound)
    assert _bearing_floor_rad(STATE, None, ()) == pytest.approx(bound)
    sigma = 2.0 / CAM.fx
    # A filter sure of its direction (5 cm at 600 m): the floor is k times the scatter.
    f = _bearing_floor_rad(STATE, _track(r, 0.05), _approach(r, bearing_noise_rad=sigma))
    assert f == pytest.approx(CFG.bearing_scatter_k * sigma, rel=0.3)
    # One as unsure as the scatter itself needs no floor beyond the mast shake's.
    f = _bearing_floor_rad(STATE, _track(r, r * sigma), _approach(r, bearing_noise_rad=sigma))
    assert f == pytest.approx(bound)


def test_chain_rules_on_a_clean_approach_and_on_a_still_object() -> None:
    fixes = _approach(600.0, range_noise=0.005)
    residuals = tuple((f[0], 0.004 * math.sin(7.0 * f[0])) for f in fixes[-15:])
    offsets = tuple((f[0], 0.01, 60.0) for f in fixes[-30:])
    assert chain_rules_reason(residuals, fixes, offsets, CFG) == "ok"
    still = tuple((f[0], 50.0, 10.0, 600.0 * (1.0 + 0.01 * math.sin(f[0]))) for f in fixes)
    assert chain_rules_reason(residuals, still, offsets, CFG) == "not-moving"
    scattered = tuple((t, 0.05 * (-1) ** i) for i, (t, _) in enumerate(residuals))
    assert chain_rules_reason(scattered, fixes, offsets, CFG) == "inconsistent"
    drifting = tuple((t, 0.01 + 0.2 * t, s) for t, _, s in offsets)
    assert chain_rules_reason(residuals, fixes, drifting, CFG) == "unsteady-tips"


@pytest.mark.parametrize(
    "field", ["min_span_floor_px", "scatter_floor_k", "bearing_scatter_k", "residual_median_k"]
)
@pytest.mark.parametrize("value", [-0.1, math.nan, math.inf], ids=str)
def test_config_rejects_bad_floor_settings(field: str, value: float) -> None:
    kwargs: dict[str, Any] = {field: value}
    with pytest.raises(ValueError, match=field):
        ChainConfig(wingspan_m=8.5, **kwargs)


finite = st.floats(-1e7, 1e7, allow_nan=False)
anything = st.floats(allow_nan=True, allow_infinity=True)


@settings(max_examples=200, deadline=None)
@given(
    fixes=st.lists(st.tuples(finite, anything, anything, anything), max_size=40),
    residuals=st.lists(st.tuples(finite, anything), max_size=20),
    pos=st.tuples(finite, finite, finite),
    sigma=st.floats(0.0, 1e6),
)
def test_floors_are_finite_and_never_below_their_bounds(
    fixes: list[tuple[float, float, float, float]],
    residuals: list[tuple[float, float]],
    pos: tuple[float, float, float],
    sigma: float,
) -> None:
    track = TrackState(
        np.array([*pos, 0.0, 0.0, -30.0]), np.eye(6) * sigma**2, 1.0, TrackStatus.CONFIRMED,
        10, 0, 1.0,
    )  # fmt: skip
    ordered = tuple(sorted(fixes))
    fr = _range_floor_frac(STATE, track, ordered, tuple(residuals))
    fb = _bearing_floor_rad(STATE, track, ordered)
    assert math.isfinite(fr) and math.isfinite(fb)
    assert fb >= CFG.bearing_floor_px / CAM.fx * (1.0 - 1e-12)
    if pos[2] > 1.0:
        span = max(_span_px(float(np.linalg.norm(pos))), 1.0)
        low = min(CFG.min_span_floor_px, CFG.span_floor_px, CFG.line_span_floor_px) / span
        assert fr >= low * (1.0 - 1e-12)


@pytest.mark.parametrize("range_m", [300.0, 1000.0, 2500.0])
def test_range_bias_frac_is_the_bias_bound_over_the_predicted_span(range_m: float) -> None:
    track = _track(range_m)
    # Without the fin cue the unmeasured crab's allowance is added (session 16,
    # tests/unit/test_pipeline_crab_allowance.py).
    crab = 1.0 / math.cos(CFG.unmeasured_crab_rad) - 1.0 if CFG.fin_arm_m is None else 0.0
    expected = CFG.pl_span_bias_px / _span_px(range_m) + crab
    assert _range_bias_frac(STATE, track) == pytest.approx(expected)
    icfg = integrity_config(STATE, track, _approach(range_m), ())
    assert icfg.range_bias_frac == pytest.approx(expected)
    assert icfg.range_floor_frac == pytest.approx(
        _range_floor_frac(STATE, track, _approach(range_m))
    )
    assert _range_bias_frac(STATE, None) == 0.0
    off = initial_state(
        CAM, ChainConfig(wingspan_m=8.5, pl_span_bias_px=0.0, unmeasured_crab_rad=0.0)
    )
    assert _range_bias_frac(off, track) == 0.0


@pytest.mark.parametrize("bad", [-0.5, math.nan, math.inf])
def test_pl_span_bias_must_be_a_sane_number(bad: float) -> None:
    with pytest.raises(ValueError, match="pl_span_bias_px"):
        ChainConfig(wingspan_m=8.5, pl_span_bias_px=bad)


def _with_gap(fixes: Fixes, gap: slice, after_bias: float) -> Fixes:
    """fixes without those in gap (a coast), the ones after it off in range by after_bias."""
    out = []
    for i, (t, x, y, z) in enumerate(fixes):
        if gap.start <= i < gap.stop:
            continue
        k = 1.0 + after_bias if i >= gap.stop else 1.0
        out.append((t, x * k, y * k, z * k))
    return tuple(out)


@pytest.mark.parametrize(
    ("bias", "jumped"), [(0.0, False), (0.02, False), (-0.08, True), (0.05, True)]
)
def test_fixes_that_come_back_elsewhere_after_a_coast(bias: float, jumped: bool) -> None:
    # 3 s of fixes at 300 m with 0.5 % noise; a 0.9 s coast, then 0.5 s of fixes.
    fixes = _with_gap(_approach(300.0, range_noise=0.005), slice(45, 72), bias)
    assert _jumped_across_gap(fixes, CFG) is jumped


def test_no_gap_or_too_little_before_it_is_no_jump() -> None:
    steady = _approach(300.0, range_noise=0.005)
    assert not _jumped_across_gap(steady, CFG)
    # A gap, but all the fixes off alike (a span bias common to both sides): no jump.
    biased = tuple(
        (t, 0.9 * x, 0.9 * y, 0.9 * z) for t, x, y, z in _with_gap(steady, slice(45, 72), 0.0)
    )
    assert not _jumped_across_gap(biased, CFG)
    short_before = _with_gap(_approach(300.0), slice(3, 80), -0.1)
    assert not _jumped_across_gap(short_before, CFG)
    assert not _jumped_across_gap((), CFG)


def test_a_jump_across_a_coast_is_the_chains_reason_not_valid() -> None:
    # Every other rule passes: residuals agree, the fixes move, the fuselage holds still.
    fixes = _with_gap(_approach(300.0, range_noise=0.002), slice(45, 72), -0.08)
    t_end = fixes[-1][0]
    residuals = tuple((t_end - 0.03 * k, 0.0) for k in reversed(range(15)))
    offsets = tuple((t_end - 0.03 * k, 0.01, 100.0) for k in reversed(range(30)))
    assert chain_rules_reason(residuals, fixes, offsets, CFG) == "jumped-across-gap"
    steady = _with_gap(_approach(300.0, range_noise=0.002), slice(45, 72), 0.0)
    assert chain_rules_reason(residuals, steady, offsets, CFG) == "ok"
    off = dataclasses.replace(CFG, max_gap_jump_frac=math.inf)
    assert chain_rules_reason(residuals, fixes, offsets, off) == "ok"


@pytest.mark.parametrize("name", ["gain_step_frac", "gap_min_s", "max_gap_jump_frac"])
def test_the_new_rules_reject_nan_and_negative_settings(name: str) -> None:
    for bad in (math.nan, -0.1):
        with pytest.raises(ValueError, match=name):
            ChainConfig(wingspan_m=8.5, **cast(dict[str, Any], {name: bad}))
    ChainConfig(wingspan_m=8.5, **cast(dict[str, Any], {name: math.inf}))  # inf: the rule off
