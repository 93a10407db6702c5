"""A track that restarts on the same aircraft, and what it may stand behind afterwards.

The wild-row case (issue 4, the departure of bench_tracking, session 3): the vision latched
a span onto a ghost of the aircraft in the background, so the fixes came smoothly wrong
(22 % short, the range falling by ~4 m a frame while the aircraft receded). The track
restarted on them; 0.6 s later, after a short coast, one fix re-confirmed it and it was
valid: its protection level fitted the alert limit, its fixes agreed with it, and they
showed motion. Its range rate came only from those few fixes (1-sigma 20 m/s).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from service.tracking.filter import ApproachFilter, FilterTrack
from service.tracking.integrity import IntegrityConfig, assess
from service.tracking.output import CameraFix, TrackStatus

from ._approach import fixes, make_fix

ICFG = IntegrityConfig(flight_evidence=True)
# The chain's span sigma at 45 px on the departure's ghost (its fixes' range sigma ~11 m at
# 550 m).
GHOST_SIGMA_SPAN_PX = 1.1


def _receding(t_s: float) -> np.ndarray:
    """(3,) a departure seen from behind: 2 m right, climbing, receding at 28 m/s."""
    z = 400.0 + 28.0 * t_s
    return np.array([2.0, -0.08 * z, z])


def _ghost(t_s: float, t0_s: float) -> np.ndarray:
    """(3,) where fixes latched onto a ghost put it: the receding aircraft's bearing at t0,
    78 % of its range then, closing at 110 m/s."""
    p = _receding(t0_s)
    return p / float(np.linalg.norm(p)) * (0.78 * float(np.linalg.norm(p)) - 110.0 * (t_s - t0_s))


def _run(filt: ApproachFilter, icfg: IntegrityConfig) -> list[tuple[float, bool, float]]:
    """(range error / true range, valid, range-rate 1-sigma) after each frame: 8 s of a
    clean departure, 6 s without a fix (the track is dropped), then a new track on the
    ghost: 12 frames, 6 frames without a fix, one more."""
    rng = np.random.default_rng(11)
    track = None
    out = []
    n_clean, n_gap = 240, 180
    t0 = (n_clean + n_gap) / 30.0
    for i in range(n_clean + n_gap + 19):
        t = i / 30.0
        truth = _receding(t)
        j = i - n_clean - n_gap
        fix: CameraFix | None = None
        if i < n_clean:
            fix = make_fix(truth, t, rng, sigma_span_px=0.3)
        elif 0 <= j < 12 or j == 18:
            fix = make_fix(_ghost(t, t0), t, rng, sigma_span_px=GHOST_SIGMA_SPAN_PX)
        track = filt.advance(track, fix, t)
        if track is None:
            continue
        rep = assess(track, t, icfg)
        u = track.x[:3] / float(np.linalg.norm(track.x[:3]))
        err = float(np.linalg.norm(track.x[:3])) / float(np.linalg.norm(truth)) - 1.0
        out.append((err, rep.valid, math.sqrt(float(u @ track.p[3:, 3:] @ u))))
    return out


def test_a_restart_on_smoothly_wrong_fixes_is_not_valid() -> None:
    rows = _run(ApproachFilter(), ICFG)
    assert any(v and abs(e) < 0.02 for e, v, _ in rows[:240])  # the clean departure is valid
    assert not any(v and abs(e) > 0.2 for e, v, _ in rows)


def test_without_the_range_rate_rule_the_same_track_is_valid_and_wild() -> None:
    # What the rule is for: every other rule lets the restarted track through.
    rows = _run(ApproachFilter(), dataclasses.replace(ICFG, max_range_rate_sigma_mps=math.inf))
    wild = [(e, s) for e, v, s in rows if v and abs(e) > 0.2]
    assert wild
    assert all(s > ICFG.max_range_rate_sigma_mps for _, s in wild)


def _track(range_rate_sigma_mps: float, cross_sigma_mps: float = 1.0) -> FilterTrack:
    pos = np.array([5.0, -20.0, 500.0])
    u = pos / float(np.linalg.norm(pos))
    x = np.r_[pos, -30.0 * u]
    p = np.eye(6)
    uu = np.outer(u, u)
    p[3:, 3:] = range_rate_sigma_mps**2 * uu + cross_sigma_mps**2 * (np.eye(3) - uu)
    return FilterTrack(x, p, 2.0, TrackStatus.CONFIRMED, 60, 0, 2.0, 0, streak=60,
                       started_t_s=0.0)  # fmt: skip


@pytest.mark.parametrize(("sigma_mps", "valid"), [(2.0, True), (9.5, True), (10.5, False),
                                                  (20.0, False)])  # fmt: skip
def test_range_rate_sigma_decides(sigma_mps: float, valid: bool) -> None:
    rep = assess(_track(sigma_mps), 2.0, ICFG)
    assert rep.valid is valid
    if not valid:
        assert rep.reason == "range-rate-unknown"


def test_velocity_across_the_line_of_sight_does_not_count() -> None:
    # The bearings measure it; a poorly known bearing rate is not a poorly known range rate.
    assert assess(_track(2.0, cross_sigma_mps=25.0), 2.0, ICFG).valid


def _restarted(filt: ApproachFilter) -> tuple[FilterTrack, FilterTrack]:
    """(the track just before, the track just after) a restart on fixes 30 % off."""
    seq = fixes(150, r0_m=600.0, seed=2)
    track = None
    for t, _p, f in seq[:120]:
        track = filt.advance(track, f, t)
    assert isinstance(track, FilterTrack) and track.geo_from_track
    before: FilterTrack | None = track
    t0, _p0, f0 = seq[120]
    for j in range(filt.max_rejects):
        t = t0 + j / 30.0
        bad = dataclasses.replace(f0, t_s=t, pos_cam_m=f0.pos_cam_m * (1.3 + 0.01 * j))
        before = track if isinstance(track, FilterTrack) else None
        track = filt.advance(track, bad, t)
    assert isinstance(track, FilterTrack) and isinstance(before, FilterTrack)
    assert track.status == TrackStatus.TENTATIVE and track.started_t_s > before.started_t_s
    return before, track


def test_a_rejection_restart_keeps_the_velocity() -> None:
    filt = ApproachFilter()
    before, after = _restarted(filt)
    assert filt.restart_vel_sigma_mps is not None
    dt = after.t_s - before.t_s
    x_pred, p_pred = filt._predict(before, before.t_s + dt)
    np.testing.assert_allclose(after.x[3:], x_pred[3:], atol=1e-9)
    want = p_pred[3:, 3:] + np.eye(3) * filt.restart_vel_sigma_mps**2
    np.testing.assert_allclose(after.p[3:, 3:], want, atol=1e-9)
    assert math.sqrt(float(np.trace(after.p[3:, 3:])) / 3.0) < 4.0


def test_without_a_velocity_prior_a_restart_starts_at_rest() -> None:
    filt = ApproachFilter(restart_vel_sigma_mps=None)
    _before, after = _restarted(filt)
    np.testing.assert_allclose(after.x[3:], 0.0)
    np.testing.assert_allclose(np.diag(after.p[3:, 3:]), filt.init_vel_sigma_mps**2)
