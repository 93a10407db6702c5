"""The uplink against a fake vehicle: real pymavlink, real UDP sockets on 127.0.0.1.

Time is injected (FakeClock) wherever the assertion is about time, so nothing here depends
on how fast this machine is. Run as a script for figures on a real-time approach:
    .venv/bin/python -m tests.integration.test_mavlink_uplink
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import os
import socket
import struct
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav

from calibration.station import camera_to_geodetic, runway_to_camera
from service.adapters.mavlink_link import Uplink
from service.errors import ConfigError, InputError
from service.guidance.compute import Guidance, guidance_from_track
from service.guidance.settings import MavlinkSettings
from tests.unit.guidance._scene import make_station, on_glide_path, track_at

KEY = bytes.fromhex("5a" * 16 + "c3" * 16)
WRONG_KEY = bytes(range(32))
STATION = make_station()


def wall_base_s() -> float:
    """Fake UTC at station time 0, near the real time *now*: a receiver refuses a new signed
    stream whose timestamp is more than a minute behind its own clock, so the base is taken
    when a clock is made, never at import (a long suite would leave it minutes behind)."""
    return float(int(time.time())) - 100.0


SPEED_MPS = 60.0


class FakeClock:
    """Station clock (s) and the matching fake UTC; only advance() moves time."""

    def __init__(self) -> None:
        self.t = 100.0
        self.wall0 = wall_base_s()

    def __call__(self) -> float:
        return self.t

    def wall(self) -> float:
        return self.wall0 + self.t

    def advance(self, dt: float) -> None:
        self.t += dt


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class FakeVehicle:
    """An autopilot on a udpin socket: signs what it sends, records what it receives."""

    def __init__(self, port: int, key: bytes | None = KEY) -> None:
        self.conn = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{port}", source_system=1, source_component=1
        )
        if key is not None:
            self.conn.setup_signing(key, sign_outgoing=True, link_id=9)
        self.received: list[tuple[float, Any]] = []
        self.bad: list[str] = []

    def drain(self, now_s: float) -> None:
        while (m := self.conn.recv_msg()) is not None:
            self.received.append((now_s, m))
            if m.get_type() == "BAD_DATA":  # say why and from where, for the failure message
                self.bad.append(f"{getattr(m, 'reason', '?')} from {self.conn.last_address}")

    def heartbeat(self) -> None:
        self.conn.mav.heartbeat_send(
            mav.MAV_TYPE_FIXED_WING, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, mav.MAV_STATE_ACTIVE
        )

    def of_type(self, name: str) -> list[Any]:
        return [m for _, m in self.received if m.get_type() == name]

    def close(self) -> None:
        self.conn.close()


def truth_rwy(t_s: float) -> tuple[np.ndarray[Any, Any], np.ndarray[Any, Any]]:
    """Straight 3-degree approach at 60 m/s, 1500 m out at t = 100 s."""
    d = 1500.0 - SPEED_MPS * (t_s - 100.0)
    pos = on_glide_path(STATION, d)
    vel = np.array([SPEED_MPS, 0.0, -SPEED_MPS * math.tan(math.radians(3.0))])
    return pos, vel


def guidance_at(t_capture_s: float, seq: int, valid: bool = True) -> Guidance:
    pos, vel = truth_rwy(t_capture_s)
    g = guidance_from_track(track_at(STATION, pos, vel, t_capture_s, seq, valid=valid), STATION)
    assert g is not None
    return g


def settings_for(port: int, tmp: Path, **kw: Any) -> MavlinkSettings:
    key_file = tmp / "signing.key"
    if not key_file.exists():
        key_file.write_text(KEY.hex() + "\n", encoding="ascii")
    base: dict[str, Any] = {
        "urls": [f"udpout:127.0.0.1:{port}"],
        "signing_key_file": key_file,
        "arm_on_valid": True,
    }
    base.update(kw)
    return MavlinkSettings(**base)


@pytest.fixture
def vehicle() -> Iterator[FakeVehicle]:
    v = FakeVehicle(free_udp_port())
    yield v
    v.close()


def vehicle_port(v: FakeVehicle) -> int:
    return int(v.conn.port.getsockname()[1])


def fly(
    up: Uplink,
    v: FakeVehicle,
    clock: FakeClock,
    seconds: float,
    fps: float = 30.0,
    latency_s: float = 0.03,
    hb_ok: Callable[[float], bool] = lambda t: True,
) -> list[tuple[float, bool]]:
    """Drive the uplink frame by frame; the vehicle heartbeats at 1 Hz while hb_ok(t)."""
    link_log: list[tuple[float, bool]] = []
    next_hb = clock.t
    end = clock.t + seconds
    seq = 0
    while clock.t < end:
        if clock.t >= next_hb:
            if hb_ok(clock.t):
                v.heartbeat()
            next_hb += 1.0
        up.on_output(guidance_at(clock.t - latency_s, seq), clock.t)
        v.drain(clock.t)
        link_log.append((clock.t, up.status().link_ok))
        clock.advance(1.0 / fps)
        seq += 1
    return link_log


def rate_hz(times_s: list[float]) -> float:
    return (len(times_s) - 1) / (times_s[-1] - times_s[0])


def test_all_profiles_decode_signed_at_rate(vehicle: FakeVehicle, tmp_path: Path) -> None:
    clock = FakeClock()
    profiles = ["gps_input", "global_position_sensor", "odometry", "landing_target", "deviations"]
    cfg = settings_for(vehicle_port(vehicle), tmp_path, profiles=profiles, rate_hz=10.0)
    with Uplink(cfg, STATION, clock=clock, wall_clock=clock.wall) as up:
        fly(up, vehicle, clock, 22.0)
        status = up.status()
    rx = [m for _, m in vehicle.received]
    assert rx and all(m.get_type() != "BAD_DATA" for m in rx), vehicle.bad
    assert all(m.get_signed() for m in rx)
    # the vehicle's parser verified each signature with its key: flip its key and none pass
    types = {m.get_type() for m in rx}
    assert {
        "GPS_INPUT",
        "GLOBAL_POSITION_SENSOR",
        "ODOMETRY",
        "LANDING_TARGET",
        "NAMED_VALUE_FLOAT",
        "HEARTBEAT",
    } <= types
    gps = vehicle.of_type("GPS_INPUT")
    send_utc = [m.time_usec * 1e-6 for m in vehicle.of_type("GLOBAL_POSITION_SENSOR")]
    assert rate_hz([m.time_usec * 1e-6 for m in gps]) == pytest.approx(10.0, rel=0.10)
    assert rate_hz(send_utc) == pytest.approx(10.0, rel=0.10)
    hb_times = [t for t, m in vehicle.received if m.get_type() == "HEARTBEAT"]
    assert rate_hz(hb_times) == pytest.approx(1.0, rel=0.10)
    # guidance only after the 2 s hold-off from the first good frame with a live link
    assert gps[0].time_usec * 1e-6 - (clock.wall0 + 100.0) >= 2.0
    # every GPS_INPUT agrees with the truth within the 2-sigma it claims
    for m in gps:
        cap_t = m.time_usec * 1e-6 - clock.wall0
        lla = camera_to_geodetic(STATION, runway_to_camera(STATION, truth_rwy(cap_t)[0]))
        dn = (m.lat * 1e-7 - lla[0]) * 111_000.0
        de = (m.lon * 1e-7 - lla[1]) * 111_000.0 * math.cos(math.radians(lla[0]))
        assert math.hypot(dn, de) <= 2 * m.horiz_accuracy + 0.02
        assert abs(m.alt - (lla[2] - STATION.geoid_separation_m)) <= 2 * m.vert_accuracy + 0.02
        assert m.fix_type == 3
    # processing time = capture -> send, within the gate's limit
    assert all(m.processing_time <= 150_000 for m in vehicle.of_type("GLOBAL_POSITION_SENSOR"))
    assert status.link_ok and status.armed and status.sending
    assert status.latency.count > 0 and status.latency.max_ms is not None
    assert status.latency.max_ms <= 150.0
    json.dumps(dataclasses.asdict(status))  # JSON-serialisable as promised
    assert KEY.hex() not in json.dumps(dataclasses.asdict(status))


def test_two_links_at_once(vehicle: FakeVehicle, tmp_path: Path) -> None:
    """Several links: each gets every message, signed with its own link id."""
    second = FakeVehicle(free_udp_port())
    try:
        clock = FakeClock()
        cfg = settings_for(
            vehicle_port(vehicle),
            tmp_path,
            urls=[
                f"udpout:127.0.0.1:{vehicle_port(vehicle)}",
                f"udpout:127.0.0.1:{vehicle_port(second)}",
            ],
        )
        with Uplink(cfg, STATION, clock=clock, wall_clock=clock.wall) as up:
            next_hb = clock.t
            for i in range(180):  # 6 s at 30 fps; only the first vehicle heartbeats
                if clock.t >= next_hb:
                    vehicle.heartbeat()
                    next_hb += 1.0
                up.on_output(guidance_at(clock.t - 0.03, i), clock.t)
                vehicle.drain(clock.t)
                second.drain(clock.t)
                clock.advance(1 / 30)
        a, b = vehicle.of_type("GPS_INPUT"), second.of_type("GPS_INPUT")
        assert a and [m.time_usec for m in a] == [m.time_usec for m in b]
        ids = {m.get_msgbuf()[-13] for m in a}, {m.get_msgbuf()[-13] for m in b}
        assert ids == ({0}, {1})
    finally:
        second.close()


def test_nothing_but_heartbeat_while_disarmed_then_arm(
    vehicle: FakeVehicle, tmp_path: Path
) -> None:
    clock = FakeClock()
    cfg = settings_for(vehicle_port(vehicle), tmp_path, arm_on_valid=False)
    with Uplink(cfg, STATION, clock=clock, wall_clock=clock.wall) as up:
        fly(up, vehicle, clock, 5.0)
        assert {m.get_type() for _, m in vehicle.received} == {"HEARTBEAT"}
        assert all(m.system_status == mav.MAV_STATE_STANDBY for m in vehicle.of_type("HEARTBEAT"))
        up.arm()
        t_arm = clock.t
        fly(up, vehicle, clock, 2.0)
        gps = vehicle.of_type("GPS_INPUT")
        # the track had been good for > hold-off already: guidance flows at once
        assert gps and gps[0].time_usec * 1e-6 - clock.wall0 <= t_arm + 0.2
        up.disarm()
        n = len(vehicle.of_type("GPS_INPUT"))
        fly(up, vehicle, clock, 2.0)
        assert len(vehicle.of_type("GPS_INPUT")) == n


def test_disarm_sticks_with_arm_on_valid(vehicle: FakeVehicle, tmp_path: Path) -> None:
    clock = FakeClock()
    cfg = settings_for(vehicle_port(vehicle), tmp_path, arm_on_valid=True)
    with Uplink(cfg, STATION, clock=clock, wall_clock=clock.wall) as up:
        fly(up, vehicle, clock, 4.0)
        assert vehicle.of_type("GPS_INPUT") and up.status().armed
        up.disarm()
        n = len(vehicle.of_type("GPS_INPUT"))
        fly(up, vehicle, clock, 4.0)  # valid guidance all along: no automatic re-arm
        assert len(vehicle.of_type("GPS_INPUT")) == n and not up.status().armed


def test_invalid_and_stale_guidance_never_leaves(vehicle: FakeVehicle, tmp_path: Path) -> None:
    clock = FakeClock()
    cfg = settings_for(vehicle_port(vehicle), tmp_path, rearm_holdoff_s=0.0)
    with Uplink(cfg, STATION, clock=clock, wall_clock=clock.wall) as up:
        fly(up, vehicle, clock, 3.0)
        n = len(vehicle.of_type("GPS_INPUT"))
        assert n > 0
        for i in range(30):  # invalid, then stale (200 ms old), then frozen content
            vehicle.heartbeat()
            if i < 10:
                g: Guidance | None = guidance_at(clock.t - 0.01, 1000 + i, valid=False)
            elif i < 20:
                g = guidance_at(clock.t - 0.2, 1000 + i)
            else:
                g = guidance_at(100.0 + 2.9, 5)  # same old content over and over
            up.on_output(g, clock.t)
            vehicle.drain(clock.t)
            clock.advance(0.1)
        assert len(vehicle.of_type("GPS_INPUT")) == n
        rej = up.status().gate_rejected
        assert rej.get("invalid", 0) >= 10 and rej.get("stale", 0) >= 10


def test_link_loss_cycles(vehicle: FakeVehicle, tmp_path: Path) -> None:
    """>= 20 silences of 1-10 s: loss reported within 3.5 s, no guidance before hold-off."""
    rng = np.random.default_rng(7)
    gaps = [*rng.uniform(1.0, 10.0, size=25), 2.5, 3.8]
    g0 = guidance_at(100.0, 0)  # the content does not matter here, only its capture time
    clock = FakeClock()
    cfg = settings_for(vehicle_port(vehicle), tmp_path, link_timeout_s=3.0, rearm_holdoff_s=2.0)
    # heartbeat schedule: 1 Hz, with a silence of `gap` seconds after every 4 s of link
    hb_times: list[float] = []
    t = clock.t
    for gap in gaps:
        hb_times += [t + k for k in range(5)]
        t += 4.0 + gap
    hb_times.append(t)
    end = t + 2.5  # ends before the last heartbeat times out
    sent_hb: list[float] = []
    log: list[tuple[float, bool]] = []
    with Uplink(cfg, STATION, clock=clock, wall_clock=clock.wall) as up:
        up.on_output(None, clock.t)  # first contact: the vehicle learns the station's address
        seq = 0
        i = 0
        while clock.t < end:
            while i < len(hb_times) and hb_times[i] <= clock.t + 1e-9:
                vehicle.heartbeat()
                sent_hb.append(clock.t)
                i += 1
            up.on_output(dataclasses.replace(g0, t_capture_s=clock.t - 0.03, seq=seq), clock.t)
            vehicle.drain(clock.t)
            log.append((clock.t, up.status().link_ok))
            clock.advance(0.025)
            seq += 1
        losses = up.status().link_losses
    gps_caps = [m.time_usec * 1e-6 - clock.wall0 for m in vehicle.of_type("GPS_INPUT")]
    expected_losses = ambiguous = 0
    silences = [(a, b) for a, b in itertools.pairwise(sent_hb) if b - a > 1.06]
    assert len(silences) == len([g for g in gaps if g > 1.06])
    for a, b in silences:
        down = [tt for tt, ok in log if a < tt < b + 0.5 and not ok]
        if b - a > 3.0 + 0.03:
            expected_losses += 1
            assert down and down[0] - a <= 3.5, (a, b)
            first = min(c for c in gps_caps if c > a + 3.0)
            assert first >= b + 2.0 - 0.03 - 0.025, (a, b, first)  # hold-off after the return
        elif b - a < 3.0 - 0.03:
            assert not down, (a, b)
            assert [c for c in gps_caps if a < c < b], (a, b)  # guidance never stopped
        else:
            ambiguous += 1  # within a frame of the 3 s timeout
    assert expected_losses >= 20
    assert expected_losses <= losses <= expected_losses + ambiguous


def test_downlink_telemetry_and_timesync(vehicle: FakeVehicle, tmp_path: Path) -> None:
    clock = FakeClock()
    cfg = settings_for(vehicle_port(vehicle), tmp_path)
    with Uplink(cfg, STATION, clock=clock, wall_clock=clock.wall) as up:
        up.on_output(None, clock.t)
        vehicle.drain(clock.t)  # the station's heartbeat: the vehicle now knows where it is
        v = vehicle.conn.mav
        vehicle.heartbeat()
        v.global_position_int_send(1000, 473_977_000, 85_456_000, 512_340, 62_100, 1200, 0, 300, 0)
        v.gps_raw_int_send(1, 3, 473_977_100, 85_456_100, 512_000, 90, 120, 2500, 9000, 14)
        v.attitude_send(1000, 0.1, -0.05, 1.5, 0.0, 0.0, 0.0)
        v.altitude_send(1, 500.0, 510.0, 510.2, 60.0, 55.0, 58.0)
        v.system_time_send(int((clock.wall() + 0.25) * 1e6), 1000)
        v.timesync_send(0, 123_456_789)
        clock.advance(0.01)
        up.on_output(None, clock.t)
        vehicle.drain(clock.t)
        st = up.status()
    assert st.link_ok and st.vehicle_heartbeat_age_s == pytest.approx(0.0)  # read this frame
    assert st.vehicle_global_position is not None and st.vehicle_gps is not None
    assert st.vehicle_global_position.lat_deg == pytest.approx(47.3977)
    assert st.vehicle_gps.satellites_visible == 14
    assert st.vehicle_attitude is not None and st.vehicle_attitude.yaw_rad == pytest.approx(1.5)
    assert st.vehicle_altitude is not None and st.vehicle_altitude.alt_terrain_m == 55.0
    assert st.vehicle_time_offset_s == pytest.approx(0.24, abs=1e-3)  # 0.25 ahead, 0.01 later
    replies = vehicle.of_type("TIMESYNC")
    assert st.timesync_replies == 1 and len(replies) == 1
    assert replies[0].ts1 == 123_456_789 and replies[0].get_signed()
    assert replies[0].tc1 == pytest.approx(clock.wall() * 1e9, rel=1e-9)
    json.dumps(dataclasses.asdict(st))


def test_odometry_reset_counter_steps_after_a_loss(vehicle: FakeVehicle, tmp_path: Path) -> None:
    clock = FakeClock()
    cfg = settings_for(vehicle_port(vehicle), tmp_path, profiles=["odometry"], rearm_holdoff_s=0.5)
    with Uplink(cfg, STATION, clock=clock, wall_clock=clock.wall) as up:
        fly(up, vehicle, clock, 3.0)
        first = {m.reset_counter for m in vehicle.of_type("ODOMETRY")}
        for _ in range(5):  # the track is lost for half a second
            up.on_output(None, clock.t)
            clock.advance(0.1)
        n = len(vehicle.of_type("ODOMETRY"))
        fly(up, vehicle, clock, 2.0)
        after = {m.reset_counter for m in vehicle.of_type("ODOMETRY")[n:]}
    assert len(first) == 1 and len(after) == 1
    assert after.pop() == (first.pop() + 1) % 256


def test_lost_timestamp_file_keeps_signing_and_says_so(
    vehicle: FakeVehicle, tmp_path: Path
) -> None:
    clock = FakeClock()
    ts_dir = tmp_path / "state"
    ts_dir.mkdir()
    cfg = settings_for(
        vehicle_port(vehicle),
        tmp_path,
        signing_timestamp_file=ts_dir / "ts.json",
        signing_timestamp_save_s=1.0,
    )
    with Uplink(cfg, STATION, clock=clock, wall_clock=clock.wall) as up:
        fly(up, vehicle, clock, 3.0)
        (ts_dir / "ts.json").unlink()
        ts_dir.rmdir()  # the disk went away
        n = len(vehicle.of_type("GPS_INPUT"))
        fly(up, vehicle, clock, 3.0)
        st = up.status()
    assert len(vehicle.of_type("GPS_INPUT")) > n and st.signing_persist_errors >= 2
    assert all(m.get_signed() for _, m in vehicle.received)


def test_key_from_environment(vehicle: FakeVehicle, tmp_path: Path) -> None:
    clock = FakeClock()
    cfg = MavlinkSettings(
        urls=[f"udpout:127.0.0.1:{vehicle_port(vehicle)}"],
        signing_timestamp_file=tmp_path / "ts.json",
        arm_on_valid=True,
    )
    env = {"RUNWAY_TRACKER_SIGNING_KEY": KEY.hex().upper()}
    with Uplink(cfg, STATION, clock=clock, wall_clock=clock.wall, env=env) as up:
        fly(up, vehicle, clock, 5.0)
    assert vehicle.of_type("GPS_INPUT") and all(m.get_signed() for _, m in vehicle.received)
    assert (tmp_path / "ts.json").exists()


@pytest.mark.parametrize(
    "setup,error,match",
    [
        ("no_key", ConfigError, "signing is required"),
        ("bad_key", InputError, "expected 64 hex characters"),
        ("missing_key", InputError, "cannot read"),
        ("port_in_use", InputError, "cannot be opened"),
        ("no_serial", InputError, "cannot be opened"),
        ("bad_timestamp_file", InputError, "signing timestamp file"),
        ("unwritable_timestamp_file", InputError, "cannot write it"),
    ],
)
def test_bad_setup_errors(tmp_path: Path, setup: str, error: type[Exception], match: str) -> None:
    key_file = tmp_path / "k"
    key_file.write_text(KEY.hex(), encoding="ascii")
    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    busy.bind(("127.0.0.1", 0))
    kw: dict[str, Any] = {"urls": ["udpout:127.0.0.1:9"], "signing_key_file": key_file}
    if setup == "no_key":
        kw.pop("signing_key_file")
    elif setup == "bad_key":
        key_file.write_text("abc", encoding="ascii")
    elif setup == "missing_key":
        kw["signing_key_file"] = tmp_path / "nope"
    elif setup == "port_in_use":
        kw["urls"] = [f"udpin:127.0.0.1:{busy.getsockname()[1]}"]
    elif setup == "no_serial":
        kw["urls"] = ["/dev/ttyNOSUCH0:57600"]
    elif setup == "unwritable_timestamp_file":
        kw["signing_timestamp_file"] = tmp_path / "no-such-dir" / "ts.json"
    elif setup == "bad_timestamp_file":
        (tmp_path / "k.timestamp").write_text("{garbage", encoding="utf-8")
    with pytest.raises(error, match=match) as exc, Uplink(MavlinkSettings(**kw), STATION, env={}):
        pass
    assert KEY.hex() not in str(exc.value)
    busy.close()


def _signing_ts(m: Any) -> int:
    buf = m.get_msgbuf()
    lo, hi = struct.unpack("<IH", bytes(buf[-12:-6]))
    return int(lo + (hi << 32))


def test_twenty_restarts_never_sign_lower(vehicle: FakeVehicle, tmp_path: Path) -> None:
    """Alternate clean exits and SIGKILL-like crashes; the UTC clock even steps backwards."""
    port = vehicle_port(vehicle)
    previous_max = -1
    for cycle in range(20):
        pid = os.fork()
        if pid == 0:  # the station process
            code = 1
            try:
                clock = FakeClock()
                back_s = 120.0 * cycle  # the UTC clock steps backwards at every restart

                def wall(back_s: float = back_s) -> float:
                    return time.time() - back_s

                up = Uplink(settings_for(port, tmp_path), STATION, clock=clock, wall_clock=wall)
                up.__enter__()
                for _ in range(5):
                    up.on_output(None, clock.t)
                    clock.advance(1.0)
                if cycle % 2 == 0:
                    up.close()
                code = 0
            finally:
                os._exit(code)  # odd cycles: no close, no final save (a crash)
        _, status = os.waitpid(pid, 0)
        assert os.WEXITSTATUS(status) == 0
        time.sleep(0.02)
        before = len(vehicle.received)
        vehicle.drain(0.0)
        new = [m for _, m in vehicle.received[before:]]
        assert all(m.get_type() != "BAD_DATA" and m.get_signed() for m in new), cycle
        stamps = [_signing_ts(m) for m in new]
        assert len(stamps) >= 4, cycle
        assert min(stamps) > previous_max, cycle
        assert stamps == sorted(stamps)
        previous_max = max(stamps)


def main() -> int:
    """Real-time 20 s approach at 30 fps, all profiles: prints rates, the uplink's share of the
    capture -> send latency, and one sample of every message as the vehicle decoded it."""
    v = FakeVehicle(free_udp_port())
    with tempfile.TemporaryDirectory() as d:
        profiles = [
            "gps_input",
            "global_position_sensor",
            "odometry",
            "landing_target",
            "deviations",
        ]
        cfg = settings_for(vehicle_port(v), Path(d), profiles=profiles)
        t_start = time.monotonic()
        with Uplink(cfg, STATION) as up:
            next_hb = 0.0
            seq = 0
            while (now := time.monotonic()) - t_start < 20.0:
                if now >= next_hb:
                    v.heartbeat()
                    next_hb = now + 1.0
                # guidance stamped at the call: the latency printed is the uplink's own share
                # (gate, encoding, signing, sendto) of capture -> send
                g = guidance_at(100.0 + (now - t_start), seq)
                g = dataclasses.replace(g, t_capture_s=time.monotonic())
                up.on_output(g, time.monotonic())
                v.drain(time.monotonic())
                seq += 1
                time.sleep(max(0.0, t_start + seq / 30.0 - time.monotonic()))
            st = up.status()
    print("rates_hz (station):", {k: round(x, 2) for k, x in st.rates_hz.items()})
    lat = st.latency
    print(
        f"latency capture->send ms: p50 {lat.p50_ms or 0:.2f}  p99 {lat.p99_ms or 0:.2f}  "
        f"max {lat.max_ms or 0:.2f}  n={lat.count}"
    )
    for name in [
        "GPS_INPUT",
        "GLOBAL_POSITION_SENSOR",
        "ODOMETRY",
        "LANDING_TARGET",
        "NAMED_VALUE_FLOAT",
        "HEARTBEAT",
    ]:
        ms = [(t, m) for t, m in v.received if m.get_type() == name]
        if len(ms) > 1:
            r = (len(ms) - 1) / (ms[-1][0] - ms[0][0])
            signed = all(m.get_signed() for _, m in ms)
            print(f"{name}: n={len(ms)} rate at vehicle {r:.2f} Hz, signed={signed}")
            print("   ", ms[len(ms) // 2][1].to_dict())
    v.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
