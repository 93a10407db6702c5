"""Integrity monitor: valid only when confirmed, fresh, within the alert limit, consistent."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from service.tracking.filter import FilterTrack
from service.tracking.integrity import (
    IntegrityConfig,
    accuracies,
    apply,
    assess,
    reported_cov,
    stale,
)
from service.tracking.output import TrackOutput, TrackStatus
from service.tracking.tracker import TrackState

CFG = IntegrityConfig(alert_limit_m=10.0, alert_limit_range_frac=0.0)


def _track(sigma_m: float = 1.0, status: TrackStatus = TrackStatus.CONFIRMED) -> FilterTrack:
    x = np.array([5.0, -20.0, 500.0, 0.0, 0.0, -30.0])
    p = np.eye(6) * sigma_m**2
    p[3:, 3:] = np.eye(3) * 0.5**2
    return FilterTrack(x, p, 1.0, status, 10, 0, 1.0, 0, streak=10)


def _out(track: TrackState) -> TrackOutput:
    return TrackOutput(
        0, track.t_s, True, track.status, pos_cam_m=track.x[:3].copy(),
        vel_cam_mps=track.x[3:].copy(), cov_cam_m2=track.p[:3, :3].copy(),
    )  # fmt: skip


def test_confirmed_track_within_the_limit_is_valid() -> None:
    rep = assess(_track(1.0), 1.0, CFG)
    assert rep.valid and rep.reason == "ok"
    assert rep.protection_level_m == pytest.approx(CFG.protection_k * 1.0)
    assert rep.alert_limit_m == pytest.approx(10.0)


def test_accuracies_split_horizontal_vertical_and_range() -> None:
    cov = np.diag([4.0, 9.0, 16.0])
    sh, sv, sr = accuracies(np.array([0.0, 0.0, 100.0]), cov)
    assert (sh, sv, sr) == pytest.approx((math.sqrt(20.0), 3.0, 4.0))


@pytest.mark.parametrize(
    "track,t_s,reason",
    [
        (_track(3.0), 1.0, "protection-level-exceeds-alert-limit"),
        (_track(1.0, TrackStatus.COASTING), 1.0, "status-coasting"),
        (_track(1.0, TrackStatus.TENTATIVE), 1.0, "status-tentative"),
        (_track(1.0, TrackStatus.LOST), 1.0, "status-lost"),
        (_track(1.0), 1.5, "fix-too-old"),
        (replace(_track(1.0), nis_avg=40.0), 1.0, "filter-inconsistent"),
        (replace(_track(1.0), x=np.full(6, np.nan)), 1.0, "non-finite"),
        (None, 1.0, "no-track"),
        (
            replace(_track(1.0), x=np.array([5.0, -20.0, 500.0, 0.0, 0.0, -1.0])),
            1.0,
            "implausible-speed",
        ),
        (
            replace(_track(1.0), x=np.array([5.0, -20.0, 500.0, 0.0, 0.0, -300.0])),
            1.0,
            "implausible-speed",
        ),
    ],
    ids=[
        "pl",
        "coasting",
        "tentative",
        "lost",
        "old-fix",
        "nis",
        "nan",
        "none",
        "still",
        "too-fast",
    ],
)
def test_every_rule_invalidates(track: TrackState | None, t_s: float, reason: str) -> None:
    rep = assess(track, t_s, CFG)
    assert not rep.valid
    assert rep.reason == reason


def test_alert_limit_grows_with_range() -> None:
    cfg = IntegrityConfig(alert_limit_m=10.0, alert_limit_range_frac=0.1)
    rep = assess(_track(3.0), 1.0, cfg)
    assert rep.alert_limit_m == pytest.approx(10.0 + 0.1 * math.sqrt(5**2 + 20**2 + 500**2))
    assert rep.valid


def test_a_failing_monitor_makes_the_output_invalid() -> None:
    class Broken:
        status = TrackStatus.CONFIRMED

        @property
        def x(self) -> np.ndarray:
            raise RuntimeError("boom")

    rep = assess(Broken(), 1.0, CFG)  # type: ignore[arg-type]
    assert not rep.valid and rep.reason == "monitor-failure"
    out = apply(_out(_track()), Broken(), CFG)  # type: ignore[arg-type]
    assert not out.valid


def test_apply_sets_valid_and_protection_level() -> None:
    good = apply(_out(_track(1.0)), _track(1.0), CFG)
    assert good.valid and good.protection_level_m == pytest.approx(CFG.protection_k)
    bad = apply(_out(_track(3.0)), _track(3.0), CFG)
    assert not bad.valid and bad.protection_level_m == pytest.approx(3 * CFG.protection_k)
    none = apply(TrackOutput(0, 1.0, False, TrackStatus.SEARCHING), None, CFG)
    assert not none.valid and none.protection_level_m is None


@pytest.mark.parametrize(
    "now,expected", [(1.05, False), (1.07, False), (1.09, True), (math.nan, True)]
)
def test_stale_when_no_frame_arrives(now: float, expected: bool) -> None:
    last = _out(_track())
    assert stale(last, now, CFG) is expected
    assert stale(None, 1.0, CFG)


def test_range_floor_adds_along_the_line_of_sight_only() -> None:
    pos = np.array([30.0, -40.0, 1200.0])
    u = pos / np.linalg.norm(pos)
    base = np.diag([0.5, 0.5, 4.0])
    cov = reported_cov(pos, base, 0.0, 0.02)
    extra = cov - base
    r = float(np.linalg.norm(pos))
    assert float(u @ extra @ u) == pytest.approx((0.02 * r) ** 2)
    across = np.cross(u, [1.0, 0.0, 0.0])
    across /= np.linalg.norm(across)
    assert float(across @ extra @ across) == pytest.approx(0.0, abs=1e-9)
    assert np.array_equal(reported_cov(pos, base, 0.0, 0.0), base)


def test_range_bias_adds_to_the_protection_level_not_to_sigma() -> None:
    track = _track(1.0)
    r = float(np.linalg.norm(track.x[:3]))
    biased = replace(CFG, alert_limit_m=100.0, range_bias_frac=0.02)
    plain = assess(track, 1.0, replace(biased, range_bias_frac=0.0))
    rep = assess(track, 1.0, biased)
    # PL = k sigma + R b, added linearly; the 1-sigma accuracies are those without the bias.
    assert rep.protection_level_m == pytest.approx(CFG.protection_k * 1.0 + 0.02 * r)
    assert (rep.sigma_horizontal_m, rep.sigma_vertical_m, rep.sigma_range_m) == (
        plain.sigma_horizontal_m, plain.sigma_vertical_m, plain.sigma_range_m,
    )  # fmt: skip
    cov = apply(_out(track), track, biased).cov_cam_m2
    cov0 = apply(_out(track), track, replace(biased, range_bias_frac=0.0)).cov_cam_m2
    assert cov is not None and cov0 is not None
    assert np.array_equal(cov, cov0)


def test_range_bias_turns_a_track_near_the_limit_invalid() -> None:
    # k sigma = 5.33 m is within the 10 m alert limit; 1 % of ~500 m of bias is not.
    track = _track(1.0)
    assert assess(track, 1.0, CFG).valid
    rep = assess(track, 1.0, replace(CFG, range_bias_frac=0.01))
    assert not rep.valid and rep.reason == "protection-level-exceeds-alert-limit"
    nan = assess(track, 1.0, replace(CFG, range_bias_frac=math.nan))
    assert not nan.valid
