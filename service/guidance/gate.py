"""The uplink's safety gate: the one place that decides whether guidance may leave the station.

Independent of the tracker: it trusts nothing but the Guidance in front of it and the clock
reading it is given (pure: time is a parameter). Rules, checked at the moment of sending:

1. the uplink is armed, and the vehicle link is up (when required);
2. the guidance is valid, its track confirmed, and every number finite;
3. its capture time is not older than max_age_s (and not in the future) at send time;
4. its capture time is strictly newer than the last one sent by that profile (never out of
   order, never the same content twice);
5. the current run of healthy guidance has lasted rearm_holdoff_s: a loss (no guidance,
   invalid guidance, a stale arrival, a capture gap longer than max_gap_s, a vehicle link loss)
   restarts the run, so guidance resumes only after a hold-off of continuously good track.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from enum import StrEnum

from service.guidance.compute import Guidance
from service.tracking.output import TrackStatus

# A capture time this far ahead of the send clock is a clock fault, not a fresh fix.
MAX_FUTURE_S = 0.005


class Verdict(StrEnum):
    SEND = "send"
    DISARMED = "disarmed"
    LINK_DOWN = "link_down"
    NO_GUIDANCE = "no_guidance"
    INVALID = "invalid"
    NON_FINITE = "non_finite"
    STALE = "stale"
    FUTURE = "future"
    OUT_OF_ORDER = "out_of_order"
    ALREADY_SENT = "already_sent"
    HOLDOFF = "holdoff"


@dataclass(frozen=True, slots=True)
class GateConfig:
    max_age_s: float = 0.15
    rearm_holdoff_s: float = 2.0
    max_gap_s: float = 0.5
    require_link: bool = True


@dataclass(frozen=True, slots=True)
class GateState:
    """armed: operator intent. run_start_s: capture time of the first good guidance of the
    current healthy run (None = no healthy run). last_seen_s: newest capture time observed.
    """

    armed: bool = False
    run_start_s: float | None = None
    last_seen_s: float | None = None
    last_good_s: float | None = None
    link_ok: bool = False


def arm(state: GateState) -> GateState:
    return replace(state, armed=True)


def disarm(state: GateState) -> GateState:
    return replace(state, armed=False)


def is_good(g: Guidance | None) -> bool:
    """Valid, confirmed and finite."""
    return g is not None and g.valid and g.status == TrackStatus.CONFIRMED and g.numbers_finite()


def observe(
    state: GateState, cfg: GateConfig, g: Guidance | None, now_s: float, link_ok: bool
) -> tuple[GateState, Verdict]:
    """Advance the health run with one frame's guidance (or None) seen at now_s.

    Returns the new state and why this guidance is unusable (Verdict.SEND when it is usable,
    subject to the per-send checks of check_send).
    """
    s = replace(state, link_ok=link_ok)
    if cfg.require_link and not link_ok:
        return replace(s, run_start_s=None), Verdict.LINK_DOWN
    if g is None:
        return replace(s, run_start_s=None), Verdict.NO_GUIDANCE
    t = g.t_capture_s
    if s.last_seen_s is not None and not t > s.last_seen_s:
        # A duplicate or reordered frame carries no news: ignore it, but do not reward it.
        return s, Verdict.OUT_OF_ORDER
    s = replace(s, last_seen_s=t)
    verdict = _content_verdict(cfg, g, now_s)
    if verdict is not Verdict.SEND:
        return replace(s, run_start_s=None), verdict
    gap_broken = s.last_good_s is None or t - s.last_good_s > cfg.max_gap_s
    run_start = t if (s.run_start_s is None or gap_broken) else s.run_start_s
    return replace(s, run_start_s=run_start, last_good_s=t), Verdict.SEND


def _content_verdict(cfg: GateConfig, g: Guidance, now_s: float) -> Verdict:
    if not g.numbers_finite():
        return Verdict.NON_FINITE
    if not g.valid or g.status != TrackStatus.CONFIRMED:
        return Verdict.INVALID
    age_s = now_s - g.t_capture_s
    if age_s > cfg.max_age_s:
        return Verdict.STALE
    if age_s < -MAX_FUTURE_S:
        return Verdict.FUTURE
    return Verdict.SEND


def check_send(
    state: GateState,
    cfg: GateConfig,
    g: Guidance | None,
    now_s: float,
    last_sent_s: float | None,
) -> Verdict:
    """The final check, made with the clock read immediately before the bytes are written.

    last_sent_s: capture time of the last guidance this profile sent (None = nothing yet).
    """
    if not state.armed:
        return Verdict.DISARMED
    if cfg.require_link and not state.link_ok:
        return Verdict.LINK_DOWN
    if g is None:
        return Verdict.NO_GUIDANCE
    verdict = _content_verdict(cfg, g, now_s)
    if verdict is not Verdict.SEND:
        return verdict
    if last_sent_s is not None and not g.t_capture_s > last_sent_s:
        return Verdict.ALREADY_SENT if g.t_capture_s == last_sent_s else Verdict.OUT_OF_ORDER
    if state.last_seen_s is not None and g.t_capture_s < state.last_seen_s:
        return Verdict.OUT_OF_ORDER
    if state.run_start_s is None or g.t_capture_s - state.run_start_s < cfg.rearm_holdoff_s:
        return Verdict.HOLDOFF
    return Verdict.SEND


@dataclass(frozen=True, slots=True)
class RateSchedule:
    """Fixed-rate scheduler driven by the pipeline's calls (no thread, no timer).

    Long-run rate is exactly 1/period_s when called faster than that; a call up to
    tolerance_s early still counts, so a camera at exactly the send rate does not alias.
    """

    period_s: float
    next_due_s: float | None = None
    tolerance_s: float = 0.0

    def due(self, now_s: float) -> bool:
        return self.next_due_s is None or now_s >= self.next_due_s - self.tolerance_s

    def advance(self, now_s: float) -> RateSchedule:
        if self.next_due_s is None or now_s - self.next_due_s > self.period_s:
            nxt = now_s + self.period_s  # first send, or after a stall: do not burst to catch up
        else:
            nxt = self.next_due_s + self.period_s
        return replace(self, next_due_s=nxt)
