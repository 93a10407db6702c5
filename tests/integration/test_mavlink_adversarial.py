"""Hostile traffic at the station's udpin port: 10 000 each of unsigned, wrong-key, replayed
and truncated/bit-flipped frames. None may be accepted, nothing may crash, and the genuine
vehicle must still get through afterwards (no stream poisoning)."""

from __future__ import annotations

import socket
import time
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav

from service.adapters.mavlink_link import Uplink
from service.guidance.settings import MavlinkSettings
from tests.integration.test_mavlink_uplink import KEY, STATION, WRONG_KEY, FakeClock, free_udp_port

N = 10_000
GENUINE_LAT_E7 = 474_000_000
HOSTILE_LAT_E7 = 100_000_000


class Packer:
    """Builds frames as a given sender (system 1, component 1) with a given key or none."""

    def __init__(self, key: bytes | None, ts: int, link_id: int = 9) -> None:
        self.mav = mav.MAVLink(None, srcSystem=1, srcComponent=1)
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.timestamp = ts
            self.mav.signing.link_id = link_id

    def gpi(self, lat_e7: int) -> bytes:
        m = mav.MAVLink_global_position_int_message(
            1000, lat_e7, 85_500_000, 500_000, 50_000, 100, 0, 0, 9000
        )
        return bytes(m.pack(self.mav))

    def heartbeat(self) -> bytes:
        m = mav.MAVLink_heartbeat_message(
            mav.MAV_TYPE_FIXED_WING, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 4, 3
        )
        return bytes(m.pack(self.mav))

    def hostile_mix(self, i: int) -> bytes:
        k = i % 4
        if k == 0:
            return self.gpi(HOSTILE_LAT_E7)
        if k == 1:
            return self.heartbeat()
        if k == 2:
            return bytes(mav.MAVLink_attitude_message(1, 1.0, 1.0, 1.0, 0, 0, 0).pack(self.mav))
        return bytes(
            mav.MAVLink_command_long_message(250, 220, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(self.mav)
        )


def test_hostile_frames_never_accepted(tmp_path: Path) -> None:
    port = free_udp_port()
    key_file = tmp_path / "k"
    key_file.write_text(KEY.hex(), encoding="ascii")
    cfg = MavlinkSettings(urls=[f"udpin:127.0.0.1:{port}"], signing_key_file=key_file)
    clock = FakeClock()
    attacker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    dest = ("127.0.0.1", port)
    rng = np.random.default_rng(3)
    ts0 = int((time.time() - 1_420_070_400) * 100_000)
    with Uplink(cfg, STATION, clock=clock, wall_clock=clock.wall) as up:

        def pump(frames: list[bytes]) -> None:
            for i in range(0, len(frames), 100):
                for f in frames[i : i + 100]:
                    attacker.sendto(f, dest)
                up.on_output(None, clock.t)
                clock.advance(0.001)
            for _ in range(3):
                up.on_output(None, clock.t)

        def accepted() -> dict[str, int]:
            return dict(up.status().incoming_accepted)

        genuine = Packer(KEY, ts0)
        pump([genuine.heartbeat(), genuine.gpi(GENUINE_LAT_E7)])
        assert accepted() == {"HEARTBEAT": 1, "GLOBAL_POSITION_INT": 1}
        # 100 genuine frames delivered once, kept for replay
        recorded = [genuine.gpi(GENUINE_LAT_E7) for _ in range(100)]
        pump(recorded)
        assert accepted()["GLOBAL_POSITION_INT"] == 101
        base = accepted()

        unsigned = Packer(None, 0)
        pump([unsigned.hostile_mix(i) for i in range(N)])
        wrong = Packer(WRONG_KEY, 2**47)  # far-future timestamps: a poisoning attempt
        pump([wrong.hostile_mix(i) for i in range(N)])
        pump([recorded[i % 100] for i in range(N)])  # replays
        fresh = Packer(KEY, ts0 + 10**6)
        mangled: list[bytes] = []
        for i in range(N):
            f = bytearray(fresh.gpi(HOSTILE_LAT_E7) if i % 2 else fresh.heartbeat())
            if i % 3 == 0:
                f = f[: int(rng.integers(1, len(f)))]
            else:
                bit = int(rng.integers(0, len(f) * 8))
                f[bit // 8] ^= 1 << (bit % 8)
            mangled.append(bytes(f))
        pump(mangled)

        st = up.status()
        assert st.incoming_accepted == base, "a hostile frame was accepted"
        assert st.vehicle_global_position is not None
        assert round(st.vehicle_global_position.lat_deg * 1e7) == GENUINE_LAT_E7
        assert st.vehicle_attitude is None
        rejected = sum(st.incoming_rejected.values())
        print("incoming_rejected", st.incoming_rejected, "accepted", st.incoming_accepted)
        # every hostile datagram was seen and refused (a torn one may also yield a BAD_DATA)
        assert rejected >= 4 * N, st.incoming_rejected
        # the unsigned heartbeats were seen (display only) but did not make a vehicle link
        assert st.unsigned_heartbeat_age_s is not None

        # the genuine vehicle still gets through after all that (stream not poisoned)
        later = Packer(KEY, ts0 + 2 * 10**6)
        # the genuine vehicle still gets through right after all that: the stream was not
        # poisoned, and a torn datagram does not swallow the next ones
        pump([later.heartbeat() for _ in range(3)])
        st = up.status()
        assert st.incoming_accepted.get("HEARTBEAT", 0) == base["HEARTBEAT"] + 3, st

        # replays are still refused by a restarted station (receive timestamps persisted)
    with Uplink(cfg, STATION, clock=clock, wall_clock=clock.wall) as up2:
        for i in range(0, 100, 20):
            for old in recorded[i : i + 20]:
                attacker.sendto(old, dest)
            up2.on_output(None, clock.t)
        for _ in range(3):
            up2.on_output(None, clock.t)
        st2: Any = up2.status()
        assert st2.incoming_accepted == {}
        assert st2.incoming_rejected.get("bad_signature", 0) >= 50
    attacker.close()
