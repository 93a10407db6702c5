"""`runway-tracker serve` (simulated camera) with its MAVLink uplink pointed at a fake vehicle
on a real UDP socket: signed 1 Hz heartbeats from the pipeline, the vehicle's own GPS and the
link state in the API, the token-protected arm route, and the signing key nowhere in the
API's answers or the station's output.

(The GPS_INPUT-versus-truth check of the full chain needs a confirmed track from the
simulated approach; see the report of issue 7.)
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import pytest

from tests.integration.test_mavlink_uplink import KEY, FakeVehicle, free_udp_port, vehicle_port

TOKEN = "t0ken-for-the-uplink-test-0123456789"


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def get_json(url: str, token: str | None = None, method: str = "GET") -> tuple[int, Any]:
    req = urllib.request.Request(url, method=method)
    if token is not None:
        req.add_header("Authorization", f"Bearer {token}")
    try:
        with urllib.request.urlopen(req, timeout=5) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read() or b"null")


@pytest.mark.slow
def test_serve_uplink_with_fake_vehicle(tmp_path: Path) -> None:
    vehicle = FakeVehicle(free_udp_port())
    key_file = tmp_path / "signing.key"
    key_file.write_text(KEY.hex(), encoding="ascii")
    http = free_tcp_port()
    base = f"http://127.0.0.1:{http}"
    env = {**os.environ, "RUNWAY_TRACKER_TOKEN": TOKEN}
    env.pop("RUNWAY_TRACKER_SIGNING_KEY", None)
    cmd = [
        sys.executable,
        "-m",
        "service",
        "serve",
        "--port",
        str(http),
        "--no-record",
        "--mavlink",
        f"udpout:127.0.0.1:{vehicle_port(vehicle)}",
        "--uplink",
        "gps_input,global_position_sensor",
        "--signing-key-file",
        str(key_file),
    ]
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
        cwd=Path(__file__).resolve().parents[2],
    )
    try:
        deadline = time.monotonic() + 60.0
        health: Any = None
        next_hb = 0.0
        heartbeats_seen = 0
        while time.monotonic() < deadline:
            if time.monotonic() >= next_hb:
                vehicle.heartbeat()
                vehicle.conn.mav.global_position_int_send(
                    1000, 351_800_000, 1_289_400_000, 120_000, 100_000, 0, 0, 0, 0
                )
                next_hb = time.monotonic() + 0.5
            vehicle.drain(time.monotonic())
            heartbeats_seen = len(vehicle.of_type("HEARTBEAT"))
            if heartbeats_seen >= 6:
                try:
                    _, health = get_json(base + "/api/health")
                except OSError:
                    health = None
                link = (health or {}).get("link") or {}
                if link.get("link_ok") and link.get("vehicle_global_position"):
                    break
            time.sleep(0.01)
        assert heartbeats_seen >= 6, "the station sent no heartbeats"
        rx = [m for _, m in vehicle.received]
        assert all(m.get_type() != "BAD_DATA" and m.get_signed() for m in rx)
        hb = vehicle.of_type("HEARTBEAT")
        assert all(m.type == 41 and m.system_status == 3 for m in hb)  # GPS type, STANDBY
        link = health["link"]
        assert link["signing"] and link["link_ok"] and not link["armed"]
        assert link["vehicle_global_position"]["lat_deg"] == pytest.approx(35.18)
        # arming needs the token; with it the uplink arms (guidance still waits for the gate)
        code, _ = get_json(base + "/api/uplink/arm", method="POST")
        assert code == 401
        code, body = get_json(base + "/api/uplink/arm", token=TOKEN, method="POST")
        assert code == 200, body
        _, health = get_json(base + "/api/health")
        assert health["link"]["armed"]
        everything = json.dumps(health) + json.dumps(get_json(base + "/api/track")[1])
        assert KEY.hex() not in everything.lower()
    finally:
        proc.terminate()
        out = proc.communicate(timeout=20)[0]
        vehicle.close()
    assert KEY.hex() not in out.lower()
