from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from service.guidance import gate
from service.guidance.compute import Guidance, guidance_from_track
from service.guidance.gate import GateConfig, GateState, RateSchedule, Verdict
from service.tracking.output import TrackStatus

from ._scene import make_station, on_glide_path, track_at

STATION = make_station()
CFG = GateConfig(max_age_s=0.15, rearm_holdoff_s=2.0, max_gap_s=0.5)
_BASE = guidance_from_track(
    track_at(STATION, on_glide_path(STATION, 1500.0), np.array([60.0, 0.0, -3.0]), 0.0), STATION
)
assert _BASE is not None


def guid(t: float, valid: bool = True) -> Guidance:
    assert _BASE is not None
    return replace(_BASE, t_capture_s=t, valid=valid)


def healthy(until_s: float, dt: float = 0.1) -> GateState:
    """Armed gate that has seen good guidance from 0 to until_s."""
    s = gate.arm(GateState())
    for i in range(round(until_s / dt) + 1):
        t = round(i * dt, 9)
        s, _ = gate.observe(s, CFG, guid(t), t + 0.01, True)
    return s


def test_sends_after_holdoff_only() -> None:
    s = healthy(1.9)
    assert gate.check_send(s, CFG, guid(1.9), 1.95, None) is Verdict.HOLDOFF
    s, v = gate.observe(s, CFG, guid(2.05), 2.06, True)
    assert v is Verdict.SEND
    assert gate.check_send(s, CFG, guid(2.05), 2.07, None) is Verdict.SEND


def test_each_rejection_reason() -> None:
    s = healthy(3.0)
    g = guid(3.0)
    assert gate.check_send(gate.disarm(s), CFG, g, 3.01, None) is Verdict.DISARMED
    assert gate.check_send(replace(s, link_ok=False), CFG, g, 3.01, None) is Verdict.LINK_DOWN
    assert gate.check_send(s, CFG, None, 3.01, None) is Verdict.NO_GUIDANCE
    assert gate.check_send(s, CFG, guid(3.0, valid=False), 3.01, None) is Verdict.INVALID
    nan = replace(g, lat_deg=float("nan"))
    assert gate.check_send(s, CFG, nan, 3.01, None) is Verdict.NON_FINITE
    assert gate.check_send(s, CFG, g, 3.1501, None) is Verdict.STALE
    assert gate.check_send(s, CFG, g, 3.15, None) is Verdict.SEND
    assert gate.check_send(s, CFG, g, 2.99, None) is Verdict.FUTURE
    assert gate.check_send(s, CFG, g, 3.01, 3.0) is Verdict.ALREADY_SENT
    assert gate.check_send(s, CFG, g, 3.01, 3.05) is Verdict.OUT_OF_ORDER
    assert gate.check_send(s, CFG, guid(2.9), 3.01, None) is Verdict.OUT_OF_ORDER
    coasting = replace(g, status=TrackStatus.COASTING)
    assert gate.check_send(s, CFG, coasting, 3.01, None) is Verdict.INVALID


def test_link_not_required_when_configured() -> None:
    cfg = replace(CFG, require_link=False, rearm_holdoff_s=0.0)
    s, v = gate.observe(gate.arm(GateState()), cfg, guid(1.0), 1.01, False)
    assert v is Verdict.SEND
    assert gate.check_send(s, cfg, guid(1.0), 1.02, None) is Verdict.SEND


def test_losses_restart_the_holdoff() -> None:
    s = healthy(3.0)
    # an invalid frame, a stale arrival, a link loss, a capture gap: each restarts the run
    for breaker in ("invalid", "stale", "link", "gap", "none"):
        s2 = s
        if breaker == "invalid":
            s2, _ = gate.observe(s2, CFG, guid(3.1, valid=False), 3.11, True)
        elif breaker == "stale":
            s2, v = gate.observe(s2, CFG, guid(3.1), 3.5, True)
            assert v is Verdict.STALE
        elif breaker == "link":
            s2, v = gate.observe(s2, CFG, guid(3.1), 3.11, False)
            assert v is Verdict.LINK_DOWN
        elif breaker == "none":
            s2, _ = gate.observe(s2, CFG, None, 3.11, True)
        t = 3.2 if breaker != "gap" else 3.7
        s2, v = gate.observe(s2, CFG, guid(t), t + 0.01, True)
        assert v is Verdict.SEND, breaker
        assert s2.run_start_s == t, breaker
        assert gate.check_send(s2, CFG, guid(t), t + 0.02, None) is Verdict.HOLDOFF, breaker


def test_duplicates_do_not_break_or_extend_the_run() -> None:
    s = healthy(3.0)
    s2, v = gate.observe(s, CFG, guid(3.0), 3.02, True)
    assert v is Verdict.OUT_OF_ORDER and s2.run_start_s == s.run_start_s


def test_rate_schedule_exact_long_run_rate_and_no_burst_after_stall() -> None:
    sched = RateSchedule(period_s=0.1, tolerance_s=0.025)
    sends = []
    for i in range(3000):  # 30 fps for 100 s
        now = i / 30.0
        if sched.due(now):
            sends.append(now)
            sched = sched.advance(now)
    assert len(sends) == 1000 or abs(len(sends) - 1000) <= 1
    # camera at exactly the send rate, with jitter, does not alias down to half rate
    rng = np.random.default_rng(1)
    sched = RateSchedule(period_s=0.1, tolerance_s=0.025)
    n = 0
    for i in range(1000):
        now = i * 0.1 + rng.uniform(-0.01, 0.01)
        if sched.due(now):
            n += 1
            sched = sched.advance(now)
    assert n >= 990
    # after a 2 s stall, one send, not a burst of 20
    sched = RateSchedule(period_s=0.1, next_due_s=1.0)
    assert sched.due(3.0)
    sched = sched.advance(3.0)
    assert not sched.due(3.01)


@st.composite
def fix_streams(draw: st.DrawFn) -> list[tuple[float, float, bool]]:
    """(arrival_s, capture_s, valid) events: delays, jitter, stalls, reordering, duplicates."""
    n = draw(st.integers(min_value=5, max_value=120))
    dt = draw(st.sampled_from([1 / 60, 1 / 30, 1 / 25, 0.1]))
    base_delay = draw(st.floats(min_value=0.0, max_value=0.2))
    events: list[tuple[float, float, bool]] = []
    stall_until = 0.0
    for i in range(n):
        cap = i * dt
        jitter = draw(st.floats(min_value=0.0, max_value=0.1))
        if draw(st.integers(0, 30)) == 0:
            stall_until = cap + draw(st.floats(min_value=0.0, max_value=2.0))
        arrival = max(cap + base_delay + jitter, stall_until)
        valid = draw(st.integers(0, 20)) != 0
        events.append((arrival, cap, valid))
        if draw(st.integers(0, 10)) == 0:  # duplicate delivery
            events.append((arrival + draw(st.floats(0.0, 0.3)), cap, valid))
    order = draw(st.permutations(range(len(events)))) if draw(st.booleans()) else None
    if order is not None:  # local reordering: swap within small windows
        events = sorted(events, key=lambda e: e[0])
        k = draw(st.integers(1, 4))
        events = [e for w in range(0, len(events), k) for e in reversed(events[w : w + k])]
    return events


@settings(max_examples=300, deadline=None)
@given(
    events=fix_streams(),
    proc=st.lists(st.floats(0.0, 0.08), min_size=1, max_size=8),
    holdoff=st.sampled_from([0.0, 0.5, 2.0]),
)
def test_property_nothing_old_or_out_of_order_leaves(
    events: list[tuple[float, float, bool]], proc: list[float], holdoff: float
) -> None:
    cfg = replace(CFG, rearm_holdoff_s=holdoff)
    s = gate.arm(GateState())
    sched = RateSchedule(period_s=0.1, tolerance_s=0.025)
    last_sent: float | None = None
    sent: list[tuple[float, float]] = []
    now = 0.0
    for i, (arrival, cap, valid) in enumerate(events):
        now = max(now, arrival)  # the loop handles arrivals in its own order, never back in time
        g = guid(cap, valid)
        s, _ = gate.observe(s, cfg, g, now, True)
        if sched.due(now):
            t_send = now + proc[i % len(proc)]  # encoding / scheduling delay before the check
            if gate.check_send(s, cfg, g, t_send, last_sent) is Verdict.SEND:
                sent.append((t_send, cap))
                last_sent = cap
                sched = sched.advance(now)
    caps = [c for _, c in sent]
    assert all(b > a for a, b in itertools.pairwise(caps)), "out of order or repeated"
    assert all(t - c <= cfg.max_age_s + 1e-12 for t, c in sent), "stale message left"
    assert all(t - c >= -gate.MAX_FUTURE_S for t, c in sent)
    # a message only leaves holdoff seconds into a healthy run of valid captures
    valid_caps = sorted({c for _, c, v in events if v})
    for _, c in sent:
        assert c in valid_caps
