"""Integrity: a track is valid only with positive evidence of flight (issue 4).

A cloud feature whose fixes agree with each other is a still track with an uncertain
velocity: "not confidently slower than flying speed" lets it through, "confidently at
flying speed" does not. An aircraft flying straight at the camera has hardly any bearing
rate but a clear range rate, and must pass.
"""

from __future__ import annotations

import numpy as np
import pytest

from service.pipeline import ChainConfig
from service.tracking.filter import FilterTrack
from service.tracking.integrity import IntegrityConfig, assess
from service.tracking.output import TrackStatus
from service.tracking.tracker import TrackState

CFG = IntegrityConfig(alert_limit_m=10.0, alert_limit_range_frac=0.0, flight_evidence=True)
POS_M = np.array([5.0, -20.0, 500.0])


def _track(
    vel_mps: tuple[float, float, float],
    vel_cov_m2ps2: np.ndarray,
    *,
    started_t_s: float = 0.0,
    t_s: float = 2.0,
) -> FilterTrack:
    x = np.r_[POS_M, np.asarray(vel_mps, dtype=np.float64)]
    p = np.eye(6)
    p[3:, 3:] = vel_cov_m2ps2
    return FilterTrack(x, p, t_s, TrackStatus.CONFIRMED, 60, 0, t_s, 0, streak=60,
                       started_t_s=started_t_s)  # fmt: skip


def _u() -> np.ndarray:
    return np.asarray(POS_M / float(np.linalg.norm(POS_M)), dtype=np.float64)


def test_still_track_with_uncertain_velocity_is_invalid() -> None:
    # speed 1 m/s, sigma 10 m/s: the old rule (speed + 3 sigma >= 8) passed it
    tr = _track((0.5, 0.0, -0.8), np.eye(3) * 10.0**2)
    rep = assess(tr, 2.0, CFG)
    assert not rep.valid
    assert rep.reason == "no-evidence-of-flight"


def test_head_on_aircraft_with_clear_range_rate_is_valid() -> None:
    # velocity straight down the line of sight (no bearing rate), well measured
    v = tuple(float(c) for c in -30.0 * _u())
    rep = assess(_track(v, np.eye(3) * 2.0**2), 2.0, CFG)  # type: ignore[arg-type]
    assert rep.valid and rep.reason == "ok"


def test_sigma_along_the_velocity_decides_not_the_largest_axis() -> None:
    # range rate well known (sigma 2 m/s), across the line of sight poorly (30 m/s): the
    # evidence of flight is along the velocity, here the line of sight
    u = _u()
    cov = 30.0**2 * (np.eye(3) - np.outer(u, u)) + 2.0**2 * np.outer(u, u)
    v = tuple(float(c) for c in -30.0 * u)
    assert assess(_track(v, cov), 2.0, CFG).valid  # type: ignore[arg-type]
    # and the other way round: a flying-speed estimate too uncertain along itself
    cov2 = 30.0**2 * np.outer(u, u) + 2.0**2 * (np.eye(3) - np.outer(u, u))
    rep = assess(_track(v, cov2), 2.0, CFG)  # type: ignore[arg-type]
    assert not rep.valid and rep.reason == "no-evidence-of-flight"


@pytest.mark.parametrize("k", [1.0, 2.0, 3.0])
def test_lower_bound_is_speed_minus_k_sigma(k: float) -> None:
    cfg = IntegrityConfig(
        alert_limit_m=10.0, alert_limit_range_frac=0.0, flight_evidence=True, flight_evidence_k=k
    )
    u = _u()
    sig = 4.0
    for speed, ok in ((cfg.min_speed_mps + k * sig + 0.5, True),
                      (cfg.min_speed_mps + k * sig - 0.5, False)):  # fmt: skip
        v = tuple(float(c) for c in -speed * u)
        rep = assess(_track(v, np.eye(3) * sig**2), 2.0, cfg)  # type: ignore[arg-type]
        assert rep.valid is ok, (k, speed, rep.reason)


def test_young_track_has_no_evidence_yet() -> None:
    v = tuple(float(c) for c in -30.0 * _u())
    cov = np.eye(3) * 1.0
    young = _track(v, cov, started_t_s=1.95, t_s=2.0)  # type: ignore[arg-type]
    rep = assess(young, 2.0, CFG)
    assert not rep.valid and rep.reason == "no-evidence-of-flight"
    old = _track(v, cov, started_t_s=1.99 - CFG.min_flight_evidence_s, t_s=2.0)  # type: ignore[arg-type]
    assert assess(old, 2.0, CFG).valid


def test_track_without_a_start_time_is_never_valid() -> None:
    x = np.r_[POS_M, -30.0 * _u()]
    p = np.eye(6)
    tr = TrackState(x, p, 2.0, TrackStatus.CONFIRMED, 60, 0, 2.0)
    rep = assess(tr, 2.0, CFG)
    assert not rep.valid and rep.reason == "no-evidence-of-flight"


def test_zero_velocity_is_invalid() -> None:
    rep = assess(_track((0.0, 0.0, 0.0), np.eye(3) * 100.0), 2.0, CFG)
    assert not rep.valid


def test_rule_is_off_unless_asked_for_and_on_in_the_chain() -> None:
    tr = _track((0.5, 0.0, -0.8), np.eye(3) * 10.0**2)
    assert assess(tr, 2.0, IntegrityConfig(alert_limit_m=10.0, alert_limit_range_frac=0.0)).valid
    assert ChainConfig(wingspan_m=8.5).integrity.flight_evidence
