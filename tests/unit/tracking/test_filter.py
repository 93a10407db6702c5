"""ApproachFilter: accuracy over time, honest covariance, track management, gating."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from service.tracking.filter import (
    ApproachFilter,
    FilterTrack,
    at_final_scale,
    measurement,
    measurement_jacobian,
    process_noise,
    rts_smooth,
    smooth_outputs,
)
from service.tracking.integrity import reported_cov
from service.tracking.output import CameraFix, TrackOutput, TrackStatus
from service.tracking.tracker import TrackState

from ._approach import fixes, true_pos


def _run(
    filt: ApproachFilter, seq: list[tuple[float, CameraFix | None]]
) -> list[TrackState | None]:
    track: TrackState | None = None
    out: list[TrackState | None] = []
    for t, f in seq:
        track = filt.advance(track, f, t)
        out.append(track)
    return out


def test_measurement_jacobian_matches_finite_differences() -> None:
    p = np.array([30.0, -80.0, 1500.0])
    jac = measurement_jacobian(p)
    num = np.zeros((3, 3))
    for k in range(3):
        d = np.zeros(3)
        d[k] = 1e-3
        num[:, k] = (measurement(p + d) - measurement(p - d)) / 2e-3
    np.testing.assert_allclose(jac, num, rtol=1e-6, atol=1e-12)


def test_process_noise_is_small_along_the_line_of_sight() -> None:
    p = np.array([0.0, 0.0, 1000.0])
    q = process_noise(0.1, p, 0.05, 2.0)
    assert q[2, 2] == pytest.approx(0.05 * 0.1**3 / 3)
    assert q[0, 0] == pytest.approx(2.0 * 0.1**3 / 3)
    np.testing.assert_allclose(q, q.T)
    assert np.all(np.linalg.eigvalsh(q) >= -1e-15)


def test_filter_beats_the_single_frame_fix_tenfold_at_long_range() -> None:
    seq = fixes(900, r0_m=2500.0, seed=3)
    states = _run(ApproachFilter(heading=False), [(t, f) for t, _, f in seq])
    err_fix, err_trk = [], []
    for (_, p, f), s in zip(seq[300:], states[300:], strict=True):
        assert s is not None and s.status == TrackStatus.CONFIRMED
        err_fix.append(f.range_m - float(np.linalg.norm(p)))
        err_trk.append(float(np.linalg.norm(s.x[:3])) - float(np.linalg.norm(p)))
    rmse_fix = math.sqrt(float(np.mean(np.square(err_fix))))
    rmse_trk = math.sqrt(float(np.mean(np.square(err_trk))))
    assert rmse_trk < rmse_fix / 10.0


def test_two_sigma_covers_the_truth_about_95_percent() -> None:
    inside = total = 0
    for seed in range(4):
        seq = fixes(600, r0_m=1500.0, seed=seed)
        states = _run(ApproachFilter(heading=False), [(t, f) for t, _, f in seq])
        for (_, p, _), s in zip(seq[150:], states[150:], strict=True):
            assert s is not None
            pos = s.x[:3]
            u = pos / np.linalg.norm(pos)
            sig = math.sqrt(float(u @ s.p[:3, :3] @ u))
            inside += abs(float(np.linalg.norm(pos) - np.linalg.norm(p))) <= 2 * sig
            total += 1
    assert 0.88 <= inside / total <= 0.995


def test_confirms_after_confirm_hits_then_coasts_invalid_at_once() -> None:
    seq = fixes(10, r0_m=800.0)
    feed: list[tuple[float, CameraFix | None]] = [(t, f) for t, _, f in seq[:6]]
    feed += [(seq[6][0], None)]
    states = _run(ApproachFilter(confirm_hits=4), feed)
    st = [s.status for s in states if s is not None]
    assert st[:3] == [TrackStatus.TENTATIVE] * 3
    assert st[3:6] == [TrackStatus.CONFIRMED] * 3
    assert st[6] == TrackStatus.COASTING


def test_lost_after_max_coast_then_dropped() -> None:
    filt = ApproachFilter(confirm_hits=3, max_coast_s=0.2, lost_keep_s=0.5)
    seq = fixes(8, r0_m=800.0)
    feed: list[tuple[float, CameraFix | None]] = [(t, f) for t, _, f in seq]
    feed += [(8 / 30 + k / 30, None) for k in range(30)]
    states = _run(filt, feed)
    statuses = [None if s is None else s.status for s in states]
    i_lost = statuses.index(TrackStatus.LOST)
    assert all(s == TrackStatus.COASTING for s in statuses[8:i_lost])
    assert (i_lost - 8) / 30 == pytest.approx(0.2, abs=2 / 30)
    lost = states[i_lost]
    assert lost is not None and lost.hits == 0  # the pipeline searches the whole frame again
    assert statuses[-1] is None


def test_reacquires_a_lost_track_with_its_velocity() -> None:
    filt = ApproachFilter(confirm_hits=3, max_coast_s=0.2, lost_keep_s=3.0)
    seq = fixes(300, r0_m=1000.0, seed=5)
    feed: list[tuple[float, CameraFix | None]] = [
        (t, None if 120 <= i < 150 else f) for i, (t, _, f) in enumerate(seq)
    ]
    states = _run(filt, feed)
    back = states[150]
    assert isinstance(back, FilterTrack)
    assert back.status == TrackStatus.TENTATIVE
    assert back.started_t_s == 0.0  # the same track, not a new one
    assert back.x[5] == pytest.approx(-30.0, abs=3.0)  # its closing speed survived the gap
    later = states[160]
    assert later is not None and later.status == TrackStatus.CONFIRMED


def test_gate_rejects_a_distractor_and_keeps_the_track() -> None:
    filt = ApproachFilter(confirm_hits=3)
    seq = fixes(60, r0_m=800.0)
    states = _run(filt, [(t, f) for t, _, f in seq[:59]])
    before = states[-1]
    assert before is not None and before.status == TrackStatus.CONFIRMED
    t = seq[59][0]
    bird = CameraFix(t, np.array([-40.0, -60.0, 300.0]), np.eye(3) * 4.0, 308.0, 2.0)
    after = filt.advance(before, bird, t)
    assert after is not None
    assert after.status == TrackStatus.COASTING
    assert after.rejected_in_row == 1
    assert np.linalg.norm(after.x[:3] - true_pos(t, 800.0)) < 5.0


def test_consecutive_rejections_restart_the_track_on_the_new_target() -> None:
    filt = ApproachFilter(confirm_hits=3, max_rejects=3)
    seq = fixes(40, r0_m=800.0)
    track = _run(filt, [(t, f) for t, _, f in seq])[-1]
    other = np.array([-40.0, -60.0, 300.0])
    for k in range(3):
        t = 40 / 30 + k / 30
        track = filt.advance(track, CameraFix(t, other + k * 0.01, np.eye(3), 307.0, 1.0), t)
    assert track is not None and track.status == TrackStatus.TENTATIVE
    assert np.linalg.norm(track.x[:3] - other) < 1.0


@pytest.mark.parametrize("kind", ["frozen", "same-time"])
def test_frozen_frames_are_no_fix(kind: str) -> None:
    filt = ApproachFilter(confirm_hits=3)
    seq = fixes(20, r0_m=800.0)
    track = _run(filt, [(t, f) for t, _, f in seq])[-1]
    assert isinstance(track, FilterTrack) and track.status == TrackStatus.CONFIRMED
    last = seq[-1][2]
    t = seq[-1][0] + (1 / 30 if kind == "frozen" else 0.0)
    again = filt.advance(track, last, t)
    assert again is not None and again.status == TrackStatus.COASTING


@pytest.mark.parametrize(
    "pos,sigma",
    [
        (np.array([np.nan, 0.0, 500.0]), 1.0),
        (np.array([0.0, 0.0, -500.0]), 1.0),
        (np.array([0.0, 0.0, 500.0]), math.inf),
        (np.array([0.0, 0.0, 500.0]), 0.0),
        (np.array([0.0, 0.0, 500.0]), 1e6),
    ],
    ids=["nan", "behind", "inf-sigma", "zero-sigma", "sub-pixel"],
)
def test_unusable_fixes_never_start_or_move_a_track(pos: np.ndarray, sigma: float) -> None:
    filt = ApproachFilter()
    cov = np.eye(3) * (sigma**2 if math.isfinite(sigma) else 1.0)
    bad = CameraFix(0.0, pos, cov, float(np.linalg.norm(pos)), sigma)
    assert filt.advance(None, bad, 0.0) is None


def test_adopts_a_plain_track_state() -> None:
    plain = TrackState(
        np.array([0.0, 0.0, 500.0, 0.0, 0.0, -30.0]), np.eye(6), 0.0,
        TrackStatus.CONFIRMED, 10, 0, 0.0,
    )  # fmt: skip
    nxt = ApproachFilter().advance(plain, None, 1 / 30)
    assert isinstance(nxt, FilterTrack) and nxt.status == TrackStatus.COASTING


def test_rts_smoother_improves_on_the_filter() -> None:
    filt = ApproachFilter(heading=False)
    seq = fixes(450, r0_m=1500.0, seed=7)
    states = [s for s in _run(filt, [(t, f) for t, _, f in seq]) if isinstance(s, FilterTrack)]
    assert len(states) == len(seq)
    sm = rts_smooth(states, filt.q_along_m2ps3, filt.q_cross_m2ps3)
    truth = [p for _, p, _ in seq]
    e_f = [float(np.linalg.norm(s.x[:3] - p)) for s, p in zip(states[30:], truth[30:], strict=True)]
    e_s = [float(np.linalg.norm(s.x[:3] - p)) for s, p in zip(sm[30:], truth[30:], strict=True)]
    assert float(np.mean(e_s)) < 0.9 * float(np.mean(e_f))
    assert rts_smooth([], 0.1, 1.0) == []


def test_smooth_outputs_replaces_positions_per_track_segment() -> None:
    filt = ApproachFilter(heading=False)
    seq = fixes(300, r0_m=1500.0, seed=8)
    items: list[tuple[TrackOutput, TrackState | None]] = []
    track: TrackState | None = None
    for i, (t, _, f) in enumerate(seq):
        fix = None if 100 <= i < 180 else f  # lost, dropped and restarted: two segments
        track = filt.advance(track, fix, t)
        if track is None:
            items.append((TrackOutput(i, t, False, TrackStatus.SEARCHING), None))
            continue
        ok = track.status == TrackStatus.CONFIRMED
        pos, cov = track.x[:3].copy(), track.p[:3, :3].copy()
        out = TrackOutput(i, t, ok, track.status, pos_cam_m=pos, cov_cam_m2=cov)
        items.append((out, track))
    starts = {s.started_t_s for _, s in items if isinstance(s, FilterTrack)}
    assert len(starts) == 2
    sm = smooth_outputs(items, filt)
    assert len(sm) == len(items)
    assert [o.valid for o in sm] == [o.valid for o, _ in items]
    truth = [p for _, p, _ in seq]
    e_f = [float(np.linalg.norm(o.pos_cam_m - truth[i])) for i, (o, _) in enumerate(items)
           if 30 <= i < 100 and o.pos_cam_m is not None]  # fmt: skip
    e_s = [float(np.linalg.norm(sm[i].pos_cam_m - truth[i])) for i in range(30, 100)]
    assert float(np.mean(e_s)) < float(np.mean(e_f))
    none_rows = [i for i, (_, s) in enumerate(items) if s is None]
    assert all(sm[i] is items[i][0] for i in none_rows)


def test_smooth_outputs_keeps_the_causal_monitors_uncertainty() -> None:
    """Only the position and velocity are smoothed: the reported covariances (the filter's
    plus the monitor's floors for errors that do not average out) stay the causal ones. The
    smoother's own covariance covered the truth in a third of the frames (docs/core.md,
    session 11)."""
    filt = ApproachFilter(heading=False)
    seq = fixes(200, r0_m=900.0, seed=9)
    items: list[tuple[TrackOutput, TrackState | None]] = []
    track: TrackState | None = None
    for i, (t, _, f) in enumerate(seq):
        track = filt.advance(track, f, t)
        assert track is not None
        pos = track.x[:3].copy()
        cov = reported_cov(pos, track.p[:3, :3], bearing_floor_rad=1e-4, range_floor_frac=0.005)
        out = TrackOutput(i, t, True, track.status, pos_cam_m=pos, vel_cam_mps=track.x[3:].copy(),
                          cov_cam_m2=cov, cov_vel_cam_m2ps2=track.p[3:, 3:].copy(),
                          protection_level_m=12.5)  # fmt: skip
        items.append((out, track))
    states = [s for _, s in items if isinstance(s, FilterTrack)]
    sm_states = rts_smooth(states, filt.q_along_m2ps3, filt.q_cross_m2ps3)
    sm = smooth_outputs(items, filt)
    moved = 0
    for k, (o, _) in enumerate(items):
        np.testing.assert_array_equal(sm[k].pos_cam_m, sm_states[k].x[:3])
        np.testing.assert_array_equal(sm[k].vel_cam_mps, sm_states[k].x[3:])
        assert sm[k].cov_cam_m2 is o.cov_cam_m2 and sm[k].cov_vel_cam_m2ps2 is o.cov_vel_cam_m2ps2
        assert sm[k].protection_level_m == o.protection_level_m and sm[k].valid == o.valid
        new_pos, old_pos = sm[k].pos_cam_m, o.pos_cam_m
        assert new_pos is not None and old_pos is not None
        moved += not np.array_equal(new_pos, old_pos)
    assert moved > 150


def test_the_smoother_takes_a_rescale_of_the_track_as_scale_not_motion() -> None:
    """When the applied crab moves, the filter re-scales its state (rescaled_by): the
    smoother re-expresses the earlier states at the new scale instead of smoothing across
    the step as if the aircraft had jumped."""
    filt = ApproachFilter(heading=False)
    seq = fixes(240, r0_m=700.0, seed=11)
    states = [s for s in _run(filt, [(t, f) for t, _, f in seq]) if isinstance(s, FilterTrack)]
    assert len(states) == len(seq)
    m, scale = 150, 0.98  # at frame m the track is re-scaled by 0.98 (its range 2 % shorter)
    stepped = states[:m] + [
        replace(st, x=st.x * scale, p=st.p * scale**2, rescaled_by=scale if k == m else 1.0)
        for k, st in enumerate(states[m:], start=m)
    ]
    fixed = at_final_scale(stepped)
    for k in (0, 75, m - 1):
        np.testing.assert_allclose(fixed[k].x, states[k].x * scale, rtol=1e-12)
        np.testing.assert_allclose(fixed[k].p, states[k].p * scale**2, rtol=1e-12)
    assert all(fixed[k] is stepped[k] for k in range(m, len(stepped)))
    items = [(TrackOutput(k, st.t_s, True, st.status, pos_cam_m=st.x[:3].copy()), st)
             for k, st in enumerate(stepped)]  # fmt: skip
    sm = smooth_outputs(items, filt)
    # Before the step the smoothed track holds the new scale: 2 % (10-14 m) off the old one.
    truth = [p for _, p, _ in seq]
    errs = []
    for k in range(60, m):
        pos = sm[k].pos_cam_m
        assert pos is not None
        errs.append(abs(float(np.linalg.norm(pos)) - scale * float(np.linalg.norm(truth[k]))))
    assert float(np.mean(errs)) < 1.0
