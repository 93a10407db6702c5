"""Property tests: whatever the chain hands the tracker (zero, negative, sub-pixel spans,
NaN, infinities, huge or tiny covariances, time going backwards), nothing non-finite leaves
it: every state is None or finite, and every output is finite or explicitly invalid."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from calibration.camera_file import CameraIntrinsics
from service.geometry.wingspan_range import fix_from_measurement
from service.tracking.filter import ApproachFilter
from service.tracking.heading import heading_correction
from service.tracking.integrity import IntegrityConfig, apply, assess
from service.tracking.output import CameraFix, TrackOutput, TrackStatus, WingspanMeasurement
from service.tracking.tracker import TrackState

CAM = CameraIntrinsics(
    np.array([[3630.0, 0.0, 640.0], [0.0, 3630.0, 360.0], [0.0, 0.0, 1.0]]),
    np.zeros(5),
    (1280, 720),
)
WILD = st.floats(allow_nan=True, allow_infinity=True, width=64)
FINITE = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


def _finite_state(tr: TrackState | None) -> bool:
    return tr is None or (bool(np.all(np.isfinite(tr.x))) and bool(np.all(np.isfinite(tr.p))))


def _check_output(tr: TrackState | None, t_s: float) -> None:
    out = TrackOutput(0, t_s, False, TrackStatus.SEARCHING)
    if tr is not None:
        out = TrackOutput(
            0, t_s, tr.status == TrackStatus.CONFIRMED, tr.status, pos_cam_m=tr.x[:3].copy(),
            vel_cam_mps=tr.x[3:].copy(), cov_cam_m2=tr.p[:3, :3].copy(),
        )  # fmt: skip
    out = apply(out, tr, IntegrityConfig())
    if out.valid:
        assert out.pos_cam_m is not None and np.all(np.isfinite(out.pos_cam_m))
        assert out.protection_level_m is not None and math.isfinite(out.protection_level_m)
    rep = assess(tr, t_s, IntegrityConfig())
    assert rep.valid is False or all(
        math.isfinite(v)
        for v in (rep.sigma_horizontal_m, rep.sigma_range_m, rep.protection_level_m)
    )


span_fix = st.tuples(
    st.floats(-50.0, 400.0),  # centre u
    st.floats(-50.0, 800.0),  # centre v
    st.one_of(st.floats(-20.0, 200.0), st.sampled_from([0.0, 1e-9, 0.3, -1.0])),  # span px
    st.floats(0.0, 5.0),  # sigma span px
    st.floats(-0.5, 0.5),  # tilt (rad)
)


@settings(max_examples=150, deadline=None)
@given(st.lists(st.one_of(st.none(), span_fix), min_size=1, max_size=40), st.floats(1.0, 120.0))
def test_spans_of_any_size_give_finite_states_or_none(
    seq: list[tuple[float, float, float, float, float] | None], fps: float
) -> None:
    filt = ApproachFilter(confirm_hits=2)
    track: TrackState | None = None
    for i, m in enumerate(seq):
        t = i / fps
        fix: CameraFix | None = None
        if m is not None:
            u, v, span, sig, tilt = m
            half = 0.5 * span * np.array([math.cos(tilt), math.sin(tilt)])
            c = np.array([u, v])
            tips = np.array([c - half, c + half])
            meas = WingspanMeasurement(tips, abs(span), sig, 1.0)
            fix = fix_from_measurement(CAM, meas, 8.5, t)
        track = filt.advance(track, fix, t)
        assert _finite_state(track)
        _check_output(track, t)


raw_fix = st.tuples(st.tuples(WILD, WILD, WILD), st.one_of(WILD, st.floats(-1.0, 1e4)), WILD, WILD)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.one_of(st.none(), raw_fix), WILD), min_size=1, max_size=30))
def test_garbage_fixes_and_clocks_never_leak_nan_or_inf(
    seq: list[tuple[tuple[tuple[float, float, float], float, float, float] | None, float]],
) -> None:
    filt = ApproachFilter(confirm_hits=1)
    track: TrackState | None = None
    # a healthy track first, so garbage meets the update path too
    for k in range(5):
        pos = np.array([1.0, -20.0, 400.0 - 1.0 * k])
        track = filt.advance(track, CameraFix(k / 30, pos, np.eye(3), 400.5, 1.0), k / 30)
    for item, t in seq:
        fix = None
        if item is not None:
            (x, y, z), var, r, sr = item
            with np.errstate(all="ignore"):
                cov = np.eye(3) * var
            fix = CameraFix(t, np.array([x, y, z]), cov, r, sr)
        with np.errstate(all="ignore"):
            track = filt.advance(track, fix, t)
        assert _finite_state(track)
        _check_output(track, t if math.isfinite(t) else 0.0)


@settings(max_examples=200, deadline=None)
@given(st.tuples(FINITE, FINITE, FINITE), st.tuples(WILD, WILD, WILD), st.floats(0.0, 1e4))
def test_heading_correction_is_finite_or_none(
    pos: tuple[float, float, float], vel: tuple[float, float, float], var: float
) -> None:
    with np.errstate(all="ignore"):
        corr = heading_correction(np.array(pos), np.array(vel), np.eye(3) * var)
    if corr is not None:
        assert 0.0 <= corr.factor <= 1.0
        assert math.isfinite(corr.sigma_factor) and math.isfinite(corr.yaw_rel_los_rad)
