"""Property test of the safety gate in place: the real Uplink over real UDP, driven with random
delays, jitter, stalls up to 2 s, reordered and duplicated fixes, and a clock that moves on
between the pipeline's call and the send. The fake vehicle sees nothing older than 150 ms
and nothing out of order."""

from __future__ import annotations

import dataclasses
import itertools
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from service.adapters.mavlink_link import Uplink
from tests.integration.test_mavlink_uplink import (
    STATION,
    FakeVehicle,
    free_udp_port,
    guidance_at,
    settings_for,
    vehicle_port,
    wall_base_s,
)
from tests.unit.guidance.test_gate import fix_streams

BASE = guidance_at(100.0, 0)
VEHICLE = FakeVehicle(free_udp_port())
KEY_DIR = Path(tempfile.mkdtemp(prefix="gate-prop-"))


class DriftingClock:
    """Station clock that advances a random 0-5 ms at every read (work between reads)."""

    def __init__(self, seed: int) -> None:
        self.t = 100.0
        self.wall0 = wall_base_s()
        self.rng = np.random.default_rng(seed)

    def __call__(self) -> float:
        self.t += float(self.rng.uniform(0.0, 0.005))
        return self.t

    def wall(self) -> float:
        return self.wall0 + self.t  # no advance: utc_send matches the gate's reading exactly


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(events=fix_streams(), seed=st.integers(0, 2**16))
def test_property_uplink_never_sends_old_or_out_of_order(
    events: list[tuple[float, float, bool]], seed: int
) -> None:
    run_and_check(events, seed)


def test_jittery_stream_still_gets_guidance_through() -> None:
    """The property above must not hold vacuously: a plain jittery stream is sent."""
    rng = np.random.default_rng(5)
    events = [(i / 30 + float(rng.uniform(0.0, 0.08)), i / 30, True) for i in range(150)]
    sent = run_and_check(events, 11)
    assert sent >= 20


def run_and_check(events: list[tuple[float, float, bool]], seed: int) -> int:
    clock = DriftingClock(seed)
    cfg = settings_for(
        vehicle_port(VEHICLE),
        KEY_DIR,
        profiles=["gps_input", "global_position_sensor"],
        rearm_holdoff_s=0.3,
        require_vehicle_link=False,
    )
    VEHICLE.received.clear()
    with Uplink(cfg, STATION, clock=clock, wall_clock=clock.wall) as up:
        start = clock.t
        now = start
        for arrival, cap, valid in events:
            now = max(now, start + arrival, clock.t)
            clock.t = now
            g = dataclasses.replace(BASE, t_capture_s=start + cap, valid=valid)
            up.on_output(g, now)
        VEHICLE.drain(clock.t)
    gps = VEHICLE.of_type("GLOBAL_POSITION_SENSOR")
    assert all(m.processing_time <= 150_000 for m in gps), [m.processing_time for m in gps]
    caps = [m.time_usec - m.processing_time for m in gps]
    assert all(b > a for a, b in itertools.pairwise(caps))
    gin = [m.time_usec for m in VEHICLE.of_type("GPS_INPUT")]
    assert all(b > a for a, b in itertools.pairwise(gin))
    return len(gps)
