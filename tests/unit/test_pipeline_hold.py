"""Far range: the track held on the fuselage by bearing-only fixes when the wing is not
measured (service.pipeline._measure_bearing, service.tracking.bearing_hold)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from service.commands.track import COLUMNS, row_for
from service.frame import Frame
from service.geometry.pinhole import project_points
from service.geometry.wingspan_range import fix_from_measurement
from service.pipeline import (
    ChainConfig,
    ChainState,
    _expectation,
    _measure,
    _measure_fix,
    _output,
    _recent_fixes,
    _recent_scatter,
    initial_state,
)
from service.tracking.bearing_hold import is_bearing_fix, is_bearing_measurement
from service.tracking.filter import ApproachFilter
from service.tracking.heading import ImageYaw
from service.tracking.output import WingspanMeasurement
from service.vision.background import BackgroundModel
from service.vision.target import Candidate
from tests.unit.test_pipeline_far import CAM, SKY, V0, B, far_frame

LEFT, RIGHT = 300.3, 318.7  # 18.4 px: ~1.7 km


def _held_state(cfg: ChainConfig, last_fix_t_s: float = 0.0) -> ChainState:
    """A chain with a track started on a span fix of the aircraft at t = 0."""
    tips = np.array([[LEFT, V0], [RIGHT, V0]])
    fix = fix_from_measurement(CAM, WingspanMeasurement(tips, RIGHT - LEFT, 1.0, 0.5), B, 0.0)
    assert fix is not None
    track = cfg.tracker.advance(None, fix, 0.0)
    x, y, z = (float(v) for v in fix.pos_cam_m)
    return replace(initial_state(CAM, cfg), track=track, recent_fixes=((last_fix_t_s, x, y, z),))


def _measure_only_fuselage(
    state: ChainState, t_s: float, wing_dn: float = 0.0
) -> tuple[Candidate | None, WingspanMeasurement | None, float, ImageYaw | None, str | None]:
    rng = np.random.default_rng(3)
    diff = far_frame(LEFT + 0.4, RIGHT + 0.4, wing_dn=wing_dn, rng=rng, noise_dn=0.8)
    frame = np.clip(np.round(SKY + diff), 0, 255).astype(np.uint8)
    bg = BackgroundModel(np.full((360, 640), SKY, np.float32), 0.8)
    assert state.track is not None
    eg = _expectation(state, state.track, t_s, (640, 360))
    assert eg is not None
    expect, gate = eg
    return _measure(state, bg, Frame(frame, t_s, 1), gate, expect)


def test_wingless_frame_gives_a_bearing_fix_on_the_fuselage() -> None:
    cfg = ChainConfig(wingspan_m=B, tracker=ApproachFilter())
    state = _held_state(cfg)
    t = 1.0 / 30.0
    _, meas, _, _, _ = _measure_only_fuselage(state, t)
    assert meas is not None and is_bearing_measurement(meas)
    centre = meas.tips_uv.mean(axis=0)
    assert abs(centre[0] - 0.5 * (LEFT + RIGHT) - 0.4) < 1.0 and abs(centre[1] - V0) < 1.0
    fix = _measure_fix(state, meas, t)
    assert fix is not None and is_bearing_fix(fix)
    # At the track's predicted range, along the fuselage's ray.
    assert state.track is not None
    pred = cfg.tracker.predict(state.track, t)
    assert math.isclose(fix.range_m, float(np.linalg.norm(pred.pos_cam_m)), rel_tol=1e-3)
    uv = project_points(CAM, fix.pos_cam_m.reshape(1, 3))[0]
    assert float(np.linalg.norm(uv - centre)) < 1e-3
    # The track takes it and keeps its range.
    track = cfg.tracker.advance(state.track, fix, t)
    assert track is not None and track.hits == 2
    assert math.isclose(
        float(np.linalg.norm(track.x[:3])), float(np.linalg.norm(pred.pos_cam_m)), rel_tol=1e-3
    )


def test_no_hold_when_off_or_stale() -> None:
    t = 1.0 / 30.0
    off = ChainConfig(wingspan_m=B, tracker=ApproachFilter(), bearing_hold_span_px=0.0)
    assert _measure_only_fuselage(_held_state(off), t)[1] is None
    # The track's last span fix older than bearing_hold_s: no bearing.
    cfg = ChainConfig(wingspan_m=B, tracker=ApproachFilter(), bearing_hold_s=3.0)
    assert _measure_only_fuselage(_held_state(cfg, last_fix_t_s=-3.5), t)[1] is None
    # A near aircraft (predicted span above bearing_hold_span_px) is not held either.
    near = ChainConfig(wingspan_m=B, tracker=ApproachFilter(), bearing_hold_span_px=15.0)
    assert _measure_only_fuselage(_held_state(near), t)[1] is None


def test_a_measured_wing_still_gives_a_span_fix() -> None:
    cfg = ChainConfig(wingspan_m=B, tracker=ApproachFilter())
    _, meas, _, _, _ = _measure_only_fuselage(_held_state(cfg), 1.0 / 30.0, wing_dn=-60.0)
    assert meas is not None and not is_bearing_measurement(meas)
    assert abs(meas.span_px - (RIGHT - LEFT)) < 1.5


def test_bearing_fixes_are_no_evidence_for_valid() -> None:
    cfg = ChainConfig(wingspan_m=B, tracker=ApproachFilter())
    state = _held_state(cfg)
    t = 1.0 / 30.0
    _, meas, _, _, _ = _measure_only_fuselage(state, t)
    fix = _measure_fix(state, meas, t)
    assert fix is not None and is_bearing_fix(fix)
    track = cfg.tracker.advance(state.track, fix, t)
    assert _recent_fixes(state, track, fix, restarted=False) == state.recent_fixes
    assert _recent_scatter(state, track, fix, restarted=False) == state.range_residuals


def test_a_bearing_frame_is_reported_as_such() -> None:
    """The chain's output for a held frame: no wingspan measurement, the bearing-only fix;
    the track CSV leaves the span and range columns empty and says fix_kind bearing."""
    cfg = ChainConfig(wingspan_m=B, tracker=ApproachFilter())
    state = _held_state(cfg)
    t = 1.0 / 30.0
    _, meas, _, _, _ = _measure_only_fuselage(state, t)
    fix = _measure_fix(state, meas, t)
    assert meas is not None and meas.bearing_only and fix is not None and fix.bearing_only
    track = cfg.tracker.advance(state.track, fix, t)
    out = _output(Frame(np.zeros((360, 640), np.uint8), t, 1), t_s=t, track=track, meas=meas,
                  fix=fix, gate=None)  # fmt: skip
    assert out.measurement is None and out.fix is fix
    row = dict(zip(COLUMNS, row_for(out), strict=True))
    assert row["fix_kind"] == "bearing"
    assert row["span_px"] == row["meas_range_m"] == row["sigma_range_m"] == row["tip_l_u"] == ""
    assert row["meas_z_m"] != ""
    span = fix_from_measurement(
        CAM, WingspanMeasurement(np.array([[LEFT, V0], [RIGHT, V0]]), RIGHT - LEFT, 1.0, 0.5),
        B, t,
    )  # fmt: skip
    assert span is not None and not span.bearing_only
    row = dict(zip(COLUMNS, row_for(replace(out, fix=span)), strict=True))
    assert row["fix_kind"] == "span" and row["meas_range_m"] != ""
    row = dict(zip(COLUMNS, row_for(replace(out, fix=None)), strict=True))
    assert row["fix_kind"] == ""
