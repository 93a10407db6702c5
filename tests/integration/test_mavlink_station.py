"""The whole station chain (simulated camera -> chain -> Runtime worker -> Uplink) sending
GPS_INPUT to a fake vehicle over a real UDP socket; the vehicle compares each message with
the simulator's truth for the frame it came from, against the 2-sigma accuracy the message
itself claims (issue 7: >= 95 % of the messages).

PENDING, so not a collected test yet. Seen on 2026-12-13 (chain at commit f834f18), 600 ->
300 m: the runtime marks 194 of 301 frames invalid and the good runs never last the 2 s
hold-off, so no GPS_INPUT leaves (the uplink behaves; the criterion cannot be judged). Run
outside the runtime, the chain confirms a track ~700-1100 m off while its sigma says ~12 m
(it follows a ~22 px feature; the true wingspan is ~53 px). Run it:
    .venv/bin/python -m tests.integration.test_mavlink_station [START_M] [END_M] [ALERT_LIMIT_M]
It exits 0 when the criterion holds. Rename `check_station_against_truth` to `test_...` once
the chain passes it.

Time is a fake clock shared by camera, runtime and uplink, so the result does not depend on
this machine's speed (the track filter sees exact 30 fps timestamps).
"""

from __future__ import annotations

import math
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Self

import numpy as np

from calibration.station import camera_to_geodetic
from service.adapters.mavlink_link import Uplink
from service.frame import Frame
from service.guidance.settings import MavlinkSettings
from service.pipeline import ChainConfig
from service.runtime import Runtime
from service.settings import ChainSettings
from service.sim.live import SimulatedCamera
from service.sim.scenario import make_scenario
from tests.integration.test_mavlink_uplink import (
    KEY,
    FakeClock,
    FakeVehicle,
    free_udp_port,
    vehicle_port,
)


class TruthRecordingCamera:
    """Wraps the simulated camera; remembers each frame's true position by capture time."""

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


@dataclass(frozen=True)
class StationResult:
    messages: int
    within_2sigma: int
    all_signed: bool
    rate_hz: float | None
    horiz_err_p50_m: float | None
    horiz_sigma_p50_m: float | None
    gate_rejected: dict[str, int]
    frames: int


def check_station_against_truth(
    start_range_m: float = 600.0, end_range_m: float = 300.0, alert_limit_m: float | None = None
) -> StationResult:
    """alert_limit_m: the chain's integrity limit (default: the station settings' default)."""
    if alert_limit_m is None:
        alert_limit_m = ChainSettings().alert_limit_m
    scenario = make_scenario("approach", start_range_m=start_range_m, end_range_m=end_range_m)
    clock = FakeClock()
    cam = TruthRecordingCamera(
        SimulatedCamera(scenario, loop=False, clock=clock, sleep=clock.advance)
    )
    station = cam.inner.station
    vehicle = FakeVehicle(free_udp_port())
    with tempfile.TemporaryDirectory() as d:
        key_file = Path(d) / "k"
        key_file.write_text(KEY.hex(), encoding="ascii")
        cfg = MavlinkSettings(
            urls=[f"udpout:127.0.0.1:{vehicle_port(vehicle)}"],
            signing_key_file=key_file,
            arm_on_valid=True,
            profiles=["gps_input"],
        )
        wall_minus_clock = clock.wall() - clock()
        with Uplink(cfg, station, clock=clock, wall_clock=clock.wall) as up:
            rt = Runtime(
                camera=cam.inner.intrinsics,
                station=station,
                chain=ChainConfig(wingspan_m=scenario.wingspan_m),
                source=cam,
                alert_limit_m=alert_limit_m,
                uplink=up,
                stop_at_end=True,
                clock=clock,
                clock_unix=clock.wall,
            )
            rt.start()
            next_hb = 0.0
            real_deadline = time.monotonic() + 600.0
            while rt.running and time.monotonic() < real_deadline:
                if clock() >= next_hb:
                    vehicle.heartbeat()
                    next_hb = clock() + 1.0
                vehicle.drain(clock())
                time.sleep(0.005)
            rt.stop()
            vehicle.drain(clock())
            gate_rejected = up.status().gate_rejected
            frames = int(rt.timing_stats()["frames"])
    vehicle.close()
    gps = vehicle.of_type("GPS_INPUT")
    signed = all(m.get_type() != "BAD_DATA" and m.get_signed() for _, m in vehicle.received)
    errs: list[tuple[float, float]] = []
    within = 0
    for m in gps:
        t_cap = round(m.time_usec * 1e-6 - wall_minus_clock, 6)
        near = min(cam.truth_by_t, key=lambda t: abs(t - t_cap))
        lla = camera_to_geodetic(station, cam.truth_by_t[near])
        dn = math.radians(m.lat * 1e-7 - lla[0]) * 6_371_000.0
        de = math.radians(m.lon * 1e-7 - lla[1]) * 6_371_000.0 * math.cos(math.radians(lla[0]))
        dh = math.hypot(dn, de)
        dv = abs(m.alt - (lla[2] - station.geoid_separation_m))
        errs.append((dh, m.horiz_accuracy))
        within += dh <= 2 * m.horiz_accuracy and dv <= 2 * m.vert_accuracy
    caps = [m.time_usec * 1e-6 for m in gps]
    e = np.array(errs) if errs else None
    return StationResult(
        messages=len(gps),
        within_2sigma=within,
        all_signed=signed,
        rate_hz=(len(caps) - 1) / (caps[-1] - caps[0]) if len(caps) > 1 else None,
        horiz_err_p50_m=float(np.median(e[:, 0])) if e is not None else None,
        horiz_sigma_p50_m=float(np.median(e[:, 1])) if e is not None else None,
        gate_rejected=gate_rejected,
        frames=frames,
    )


def main(argv: list[str]) -> int:
    start = float(argv[0]) if argv else 600.0
    end = float(argv[1]) if len(argv) > 1 else 300.0
    limit = float(argv[2]) if len(argv) > 2 else None
    r = check_station_against_truth(start, end, limit)
    print(r)
    ok = r.messages > 0 and r.all_signed and r.within_2sigma >= 0.95 * r.messages
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
