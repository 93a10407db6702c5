"""The whole station (simulated camera -> chain -> Runtime worker -> Uplink) sending to a fake
vehicle over a real UDP socket; the vehicle checks every message against the simulator's
truth for the frame it came from (issue 7).

Camera: the live `SimulatedCamera` (JPEG q90 round trip, 30 fps) on the approach with seed 1,
600 -> 150 m (451 frames, 15 s). Why this segment, measured on 2026-12-13 at f348dcf:
- With the default seed 0 the chain holds no valid track on any segment tried (0 of 301
  frames at 600 -> 300 m, 0/201 at 300 -> 100 m, 0/301 at 450 -> 150 m; 3/551 on an mp4v
  clip at 800 -> 250 m): it confirms a ~22 px feature ~1300 m away (PL 180-220 m, so never
  valid) and loses the aircraft (true span 51-103 px) in between. That, not the runtime or
  the uplink, is why the first version of this test sent nothing (the gate said
  "disarmed" 302 times: no good guidance ever arrived to arm it).
- With seed 1 the chain is valid on 323 of 451 frames, continuously from 443 m to 153 m;
  the runtime keeps 291 of them: it only adds the station's fixed 40 m alert limit
  (ChainSettings.alert_limit_m) to the chain's own 10 m + 10 % of range, which removes
  the far frames whose protection level lies between the two. Nothing is stale: on the fake
  clock every send is 0 ms after its capture (server.stale_after_s only affects the API).
- The run must reach ~150 m so that after the 2 s hold-off there are >= 5 s of guidance:
  the 600 -> 300 m segment ends ~80 m after the hold-off.
Aside, for whoever works on the chain: on an mp4v clip of this same approach the chain is
valid from ~395 m but its covariance is overconfident (19 of 53 GPS_INPUT within 2 sigma:
range biased +0.55 % median vs a claimed ~0.28 %, the mp4v frames' difference noise being
~0.35 grey levels against ~2.1 on the camera's).

What is checked, each in its own test on one shared run:
- every message the vehicle receives decodes and is signed with the shared key;
- GPS_INPUT at the configured 10 Hz (+-10 %) and HEARTBEAT at 1 Hz;
- every GPS_INPUT carries exactly the guidance the runtime published for that capture, only
  valid and confirmed, and only after 2 s of continuously good track (the hold-off);
- the GPS_INPUT position agrees with the simulated truth within twice the accuracy the
  message claims (horizontal and vertical) in >= 95 % of the messages.

Time is a fake clock shared by camera, runtime and uplink, so the result does not depend on
this machine's speed (the track filter sees exact 30 fps timestamps). Figures, and the same
run in real time with capture-to-send latency:
    .venv/bin/python -m tests.integration.test_mavlink_station [--realtime]
    .venv/bin/python bench/bench_station_latency.py --uplink
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Self

import numpy as np
import pytest

from calibration.station import Station, camera_to_geodetic
from service.adapters.live import LiveSource
from service.adapters.mavlink_link import Uplink
from service.adapters.source import FrameSource
from service.frame import Frame
from service.guidance.compute import Guidance
from service.guidance.settings import PROFILES, MavlinkSettings, Profile
from service.pipeline import ChainConfig
from service.runtime import Runtime, Snapshot
from service.settings import ChainSettings
from service.sim.live import SimulatedCamera
from service.sim.scenario import make_scenario
from service.tracking.output import TrackStatus
from tests.integration.test_mavlink_uplink import (
    KEY,
    FakeClock,
    FakeVehicle,
    free_udp_port,
    vehicle_port,
)

SEGMENT: dict[str, Any] = {"seed": 1, "start_range_m": 600.0, "end_range_m": 150.0}
RATE_HZ = 10.0
TRUTH_SHARE = 0.95


class TruthRecordingCamera:
    """The live simulated camera (a FrameSource), remembering each frame's truth.

    truth_by_t: capture time (rounded to 1 us) -> (3,) true wing-tip midpoint in the camera
    frame, metres.
    """

    def __init__(self, inner: SimulatedCamera) -> None:
        self.inner = inner
        self.truth_by_t: dict[float, np.ndarray[Any, Any]] = {}

    @property
    def size_wh(self) -> tuple[int, int]:
        return self.inner.size_wh

    @property
    def nominal_fps(self) -> float:
        return self.inner.nominal_fps

    @property
    def corrupt_frames(self) -> int:
        return 0

    def read(self) -> Frame | None:
        f = self.inner.read()
        truth = self.inner.last_truth
        if f is not None and truth is not None:
            self.truth_by_t[round(f.t_capture_s, 6)] = np.asarray(truth.pos_cam_m)
        return f

    def __enter__(self) -> Self:
        self.inner.__enter__()
        return self

    def __exit__(
        self, a: type[BaseException] | None, b: BaseException | None, c: TracebackType | None
    ) -> None:
        self.inner.__exit__(a, b, c)


@dataclass
class StationRun:
    """What one run of the station produced, for the checks below.

    received: (vehicle clock s, message) in arrival order; published: guidance by capture time
    (rounded to 1 us) as the runtime published it; wall_minus_clock: UTC - station clock, s.
    """

    received: list[tuple[float, Any]]
    bad: list[str]
    published: dict[float, Guidance | None]
    chain_valid: int
    runtime_valid: int
    frames: int
    dropped_frames: int
    truth_by_t: dict[float, np.ndarray[Any, Any]]
    station: Station
    wall_minus_clock: float
    status: Any
    timing: dict[str, Any]

    def of_type(self, name: str) -> list[Any]:
        return [m for _, m in self.received if m.get_type() == name]

    def capture_s(self, m: Any) -> float:
        """Station-clock capture time of a GPS_INPUT (time_usec is capture UTC, whole us),
        as the key of the frame it came from (KeyError when no frame was captured then)."""
        t = m.time_usec * 1e-6 - self.wall_minus_clock
        key = min(self.published, key=lambda k: abs(k - t))
        # UTC and the station clock are read a few microseconds apart at each send (and drift
        # apart slowly in real time): 5 ms is unambiguous between frames 33 ms apart.
        if abs(key - t) > 5e-3:
            raise KeyError(f"no frame captured at {t:.6f} s (nearest {key:.6f} s)")
        return key


def run_station(
    *,
    realtime: bool = False,
    profiles: tuple[Profile, ...] = ("gps_input",),
    live_source: bool = False,
    alert_limit_m: float | None = None,
) -> StationRun:
    """Camera -> Runtime -> Uplink -> UDP -> FakeVehicle until the clip ends.

    The live simulated camera on SEGMENT. realtime=False: one fake clock (only the camera's
    waits move it); True: the monotonic clock (frames the worker is too slow for are dropped,
    latency is real). live_source (real time only): the camera behind the station's
    LiveSource capture thread, as `serve` runs it; LiveSource stamps each frame when the
    camera's read returns (after rendering), so the truth comparison is then not made.
    """
    if alert_limit_m is None:
        alert_limit_m = ChainSettings().alert_limit_m
    fake = FakeClock()
    clock: Callable[[], float] = fake if not realtime else time.monotonic
    sleep: Callable[[float], None] = fake.advance if not realtime else time.sleep
    wall: Callable[[], float] = fake.wall if not realtime else time.time
    scenario = make_scenario("approach", **SEGMENT)
    cam = TruthRecordingCamera(SimulatedCamera(scenario, loop=False, clock=clock, sleep=sleep))
    station = cam.inner.station
    source: FrameSource = cam
    if live_source:
        if not realtime:
            raise ValueError("live_source needs realtime=True (LiveSource stamps on its clock)")
        source = LiveSource(lambda: cam, name="sim", pace_fps=0.0)
    vehicle = FakeVehicle(free_udp_port())
    published: dict[float, Guidance | None] = {}
    counts = {"chain_valid": 0, "runtime_valid": 0}
    lock = threading.Lock()

    def on_snapshot(s: Snapshot) -> None:
        if s.camera_stalled or s.frame is None or s.out is None:
            return
        with lock:
            published[round(s.frame.t_capture_s, 6)] = s.guidance
            counts["chain_valid"] += bool(s.out.valid)
            counts["runtime_valid"] += bool(s.guidance is not None and s.guidance.valid)

    try:
        with tempfile.TemporaryDirectory() as d:
            key_file = Path(d) / "k"
            key_file.write_text(KEY.hex(), encoding="ascii")
            cfg = MavlinkSettings(
                urls=[f"udpout:127.0.0.1:{vehicle_port(vehicle)}"],
                signing_key_file=key_file,
                arm_on_valid=True,
                profiles=list(profiles),
                rate_hz=RATE_HZ,
            )
            wall_minus_clock = wall() - clock()
            with Uplink(cfg, station, clock=clock, wall_clock=wall) as up:
                rt = Runtime(
                    camera=cam.inner.intrinsics,
                    station=station,
                    chain=ChainConfig(wingspan_m=scenario.wingspan_m),
                    source=source,
                    alert_limit_m=alert_limit_m,
                    uplink=up,
                    stop_at_end=True,
                    clock=clock,
                    clock_unix=wall,
                )
                rt.subscribe(on_snapshot)
                vehicle.heartbeat()  # the vehicle is there before the station starts
                next_hb = clock() + 1.0
                rt.start()
                real_deadline = time.monotonic() + 900.0
                while rt.running and time.monotonic() < real_deadline:
                    if clock() >= next_hb:
                        vehicle.heartbeat()
                        next_hb += 1.0
                    vehicle.drain(clock())
                    time.sleep(0.002)
                rt.stop()
                time.sleep(0.05)
                vehicle.drain(clock())
                status = up.status()
                timing = rt.timing_stats()
    finally:
        vehicle.close()
    return StationRun(
        received=list(vehicle.received),
        bad=list(vehicle.bad),
        published=published,
        chain_valid=counts["chain_valid"],
        runtime_valid=counts["runtime_valid"],
        frames=int(timing["frames"]),
        dropped_frames=cam.inner.dropped_frames,
        truth_by_t=cam.truth_by_t,
        station=station,
        wall_minus_clock=wall_minus_clock,
        status=status,
        timing=timing,
    )


def truth_errors(run: StationRun) -> list[tuple[float, float, float, float, bool]]:
    """Per GPS_INPUT: (horizontal error, horiz_accuracy, vertical error, vert_accuracy,
    within 2 sigma on both), errors in metres against the truth of the frame it came from."""
    rows = []
    for m in run.of_type("GPS_INPUT"):
        truth = run.truth_by_t.get(run.capture_s(m))
        if truth is None:  # re-stamped by a LiveSource: no truth for this capture time
            continue
        lla = camera_to_geodetic(run.station, truth)
        dn = math.radians(m.lat * 1e-7 - lla[0]) * 6_371_000.0
        de = math.radians(m.lon * 1e-7 - lla[1]) * 6_371_000.0 * math.cos(math.radians(lla[0]))
        dh = math.hypot(dn, de)
        dv = abs(m.alt - (lla[2] - run.station.geoid_separation_m))
        ok = dh <= 2.0 * m.horiz_accuracy and dv <= 2.0 * m.vert_accuracy
        rows.append((dh, float(m.horiz_accuracy), dv, float(m.vert_accuracy), ok))
    return rows


def rate_hz(times_s: list[float]) -> float:
    return (len(times_s) - 1) / (times_s[-1] - times_s[0]) if len(times_s) > 1 else 0.0


def gps_runs(run: StationRun) -> list[list[float]]:
    """GPS_INPUT capture times split into the runs between send pauses (> 0.5 s apart)."""
    caps = sorted(run.capture_s(m) for m in run.of_type("GPS_INPUT"))
    runs: list[list[float]] = []
    for t in caps:
        if runs and t - runs[-1][-1] <= 0.5:
            runs[-1].append(t)
        else:
            runs.append([t])
    return runs


def type_rates_hz(run: StationRun) -> dict[str, tuple[int, list[float]]]:
    """Per message type: (count, rate at the vehicle in Hz over each run of at least 1 s
    between pauses > 0.5 s), from the vehicle's receive times."""
    by_type: dict[str, list[float]] = {}
    for t, m in run.received:
        by_type.setdefault(m.get_type(), []).append(t)
    out: dict[str, tuple[int, list[float]]] = {}
    for name, ts in by_type.items():
        gap = 1.5 if name == "HEARTBEAT" else 0.5
        runs: list[list[float]] = []
        for t in ts:
            if runs and t - runs[-1][-1] <= gap:
                runs[-1].append(t)
            else:
                runs.append([t])
        out[name] = (len(ts), [round(rate_hz(r), 2) for r in runs if r[-1] - r[0] >= 1.0])
    return out


def summary(run: StationRun) -> dict[str, Any]:
    errs = truth_errors(run)
    gps = run.of_type("GPS_INPUT")
    hb_t = [t for t, m in run.received if m.get_type() == "HEARTBEAT"]
    lat = run.status.latency
    return {
        "frames": run.frames,
        "dropped_frames": run.dropped_frames,
        "chain_valid_frames": run.chain_valid,
        "runtime_valid_frames": run.runtime_valid,
        "gps_input": len(gps),
        "truth_compared": len(errs),
        "within_2sigma": sum(e[4] for e in errs),
        "share_within_2sigma": (sum(e[4] for e in errs) / len(errs)) if errs else None,
        "horiz_err_p50_m": float(np.median([e[0] for e in errs])) if errs else None,
        "horiz_acc_p50_m": float(np.median([e[1] for e in errs])) if errs else None,
        "all_signed": all(m.get_type() != "BAD_DATA" and m.get_signed() for _, m in run.received),
        "gps_rate_hz_per_run": [round(rate_hz(r), 3) for r in gps_runs(run) if len(r) > 1],
        "heartbeat_rate_hz": round(rate_hz(hb_t), 3),
        "gate_rejected": run.status.gate_rejected,
        "latency_ms": {"p50": lat.p50_ms, "p99": lat.p99_ms, "max": lat.max_ms, "n": lat.count},
    }


# ------------------------------------------------------------------------------ the tests


@pytest.fixture(scope="module")
def station_run() -> Iterator[StationRun]:
    yield run_station()


@pytest.mark.slow
def test_every_message_decodes_and_is_signed(station_run: StationRun) -> None:
    rx = [m for _, m in station_run.received]
    assert rx, "the vehicle received nothing"
    assert not station_run.bad, station_run.bad
    assert all(m.get_type() != "BAD_DATA" for m in rx)
    assert all(m.get_signed() for m in rx)
    assert {m.get_type() for m in rx} == {"HEARTBEAT", "GPS_INPUT"}


@pytest.mark.slow
def test_gps_input_and_heartbeat_at_their_rates(station_run: StationRun) -> None:
    runs = [r for r in gps_runs(station_run) if len(r) > 1]
    assert runs and sum(len(r) for r in runs) >= 50, runs  # >= 5 s of guidance
    for r in runs:
        if r[-1] - r[0] >= 1.0:
            assert rate_hz(r) == pytest.approx(RATE_HZ, rel=0.10)
    hb = [t for t, m in station_run.received if m.get_type() == "HEARTBEAT"]
    assert rate_hz(hb) == pytest.approx(1.0, rel=0.10)


@pytest.mark.slow
def test_gps_input_is_the_published_valid_guidance_after_the_holdoff(
    station_run: StationRun,
) -> None:
    gps = station_run.of_type("GPS_INPUT")
    assert gps
    for m in gps:
        g = station_run.published[station_run.capture_s(m)]
        assert g is not None and g.valid and g.status == TrackStatus.CONFIRMED
        assert m.fix_type == 3
        assert (m.lat, m.lon) == (round(g.lat_deg * 1e7), round(g.lon_deg * 1e7))
        assert m.alt == pytest.approx(g.alt_msl_m, abs=1e-3)
        assert m.horiz_accuracy == pytest.approx(g.sigma_h_m, rel=1e-6)
    # guidance starts only after 2 s of continuously good track: every frame the runtime
    # published in the 2 s before the first send was valid and confirmed
    first = min(station_run.capture_s(m) for m in gps)
    window = [g for t, g in station_run.published.items() if first - 2.0 - 1e-6 <= t <= first]
    assert len(window) >= 60  # 2 s at 30 fps, no frame lost
    assert all(g is not None and g.valid and g.status == TrackStatus.CONFIRMED for g in window)


@pytest.mark.slow
def test_gps_input_within_its_claimed_2sigma_of_truth(station_run: StationRun) -> None:
    errs = truth_errors(station_run)
    assert len(errs) >= 50
    within = sum(e[4] for e in errs)
    assert within >= TRUTH_SHARE * len(errs), f"{within} of {len(errs)} within 2 sigma"


def dump_messages(run: StationRun) -> dict[str, dict[str, Any]]:
    """One message of each type as the vehicle decoded it (all fields): the one received in
    the middle of that type's messages (mid-approach for the guidance profiles)."""
    by_type: dict[str, list[Any]] = {}
    for _, m in run.received:
        by_type.setdefault(m.get_type(), []).append(m)
    out: dict[str, dict[str, Any]] = {}
    for name, msgs in by_type.items():
        m = msgs[len(msgs) // 2]
        out[name] = {**m.to_dict(), "_signed": bool(m.get_signed()), "_of": len(msgs)}
    return out


def main(argv: list[str]) -> int:
    """python -m tests.integration.test_mavlink_station [--realtime] [--all-profiles]"""
    profiles: tuple[Profile, ...] = PROFILES if "--all-profiles" in argv else ("gps_input",)
    run = run_station(realtime="--realtime" in argv, profiles=profiles)
    s = summary(run)
    print(json.dumps(s, indent=2, default=str))
    print(json.dumps(type_rates_hz(run), default=str))
    print(json.dumps(dump_messages(run), indent=2, default=str))
    ok = (
        s["gps_input"] >= 50
        and s["all_signed"]
        and s["share_within_2sigma"] is not None
        and s["share_within_2sigma"] >= TRUTH_SHARE
    )
    print("truth criterion (>= 95 % within 2 sigma):", "PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
