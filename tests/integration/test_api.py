"""The real station (simulated camera, real chain, real SQLite, real MAVLink UDP socket) under
real uvicorn on a loopback port: every route, the websocket and the MJPEG stream."""

from __future__ import annotations

import asyncio
import csv
import io
import json
import socket
import subprocess
import sys
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import cv2
import httpx
import numpy as np
import pytest
import websockets
from prometheus_client.parser import text_string_to_metric_families

from service.adapters.recorder import RecordingReader
from service.api.context import vehicle_gps
from service.api.view import track_view
from service.guidance.compute import guidance_from_track
from service.guidance.link_status import UplinkStatus, VehiclePosition
from service.runtime import Snapshot
from service.settings import default_station
from service.tracking.output import REFUSED_OFF_CENTRE, TrackOutput, TrackStatus
from tests.e2e.station_server import TOKEN, Station, make_settings, running_station, wait_until

AUTH = {"Authorization": f"Bearer {TOKEN}"}


@pytest.fixture(scope="module")
def vehicle_socket() -> Iterator[socket.socket]:
    """A UDP socket standing in for the vehicle: the uplink sends (HEARTBEAT) to it."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(5.0)
    yield s
    s.close()


@pytest.fixture(scope="module")
def station(
    tmp_path_factory: pytest.TempPathFactory, vehicle_socket: socket.socket
) -> Iterator[Station]:
    tmp = tmp_path_factory.mktemp("api")
    key = tmp / "signing.key"
    key.write_text("ab" * 32 + "\n", encoding="ascii")
    port = vehicle_socket.getsockname()[1]
    settings = make_settings(
        tmp,
        mavlink={"urls": [f"udpout:127.0.0.1:{port}"], "signing_key_file": str(key)},
        recorder={"auto_session": False, "record_frames": True, "segment_s": 2.0},
    )
    with running_station(settings) as st:
        yield st


def test_track_has_the_contract_keys(station: Station) -> None:
    t = station.get_json("/api/track")
    for key in ("valid", "range_m", "position_camera_m", "position_geodetic", "age_s"):
        assert key in t
    assert isinstance(t["valid"], bool)
    assert t["seq"] is not None and t["age_s"] >= 0.0
    if t["position_camera_m"] is not None:
        assert len(t["position_camera_m"]) == 3
        g = t["position_geodetic"]
        assert set(g) >= {"lat_deg", "lon_deg", "alt_m"}
        assert len(t["position_runway_m"]) == 3
        assert t["range_m"] == pytest.approx(float(np.linalg.norm(t["position_camera_m"])))
    if not t["valid"]:
        assert t["invalid_reason"]


def test_track_age_grows_and_frames_advance(station: Station) -> None:
    first = station.get_json("/api/track")["seq"]
    wait_until(lambda: station.get_json("/api/track")["seq"] > first, 20, "a newer frame")


def test_history_returns_recent_points(station: Station) -> None:
    wait_until(lambda: len(station.get_json("/api/track/history")["points"]) >= 3, 20, "history")
    h = station.get_json("/api/track/history?max_points=2")
    assert len(h["points"]) <= 2
    pts = station.get_json("/api/track/history")["points"]
    seqs = [p["seq"] for p in pts]
    assert seqs == sorted(seqs)
    last_t = pts[-1]["t_capture_s"]
    assert all(p["t_capture_s"] <= last_t for p in pts)


def test_history_rejects_bad_parameters(station: Station) -> None:
    r = httpx.get(station.base + "/api/track/history?max_points=0")
    assert r.status_code == 422
    r = httpx.get(station.base + "/api/track/history?since_s=abc")
    assert r.status_code == 422


def test_health_reports_camera_pipeline_and_link(station: Station) -> None:
    h = wait_until(
        lambda: (d := station.get_json("/api/health"))["camera"]["fps"] > 0 and d,
        20,
        "frames arriving",
    )
    assert h["status"] in ("ok", "degraded")
    assert h["worker_running"] is True
    assert h["camera"]["healthy"] is True
    assert h["camera"]["lag_ms"]["p50"] is not None
    for k in ("lag_ms", "step_ms", "guidance_ms", "uplink_ms", "record_ms", "total_ms"):
        assert h["pipeline"][k]["p50"] is not None
    link = h["link"]
    assert link["signing"] is True
    assert link["link_ok"] is False  # no vehicle heartbeat on this socket
    assert "key" not in json.dumps(link).lower().replace("signing_key_file", "")


def test_uplink_sends_signed_heartbeats_to_the_vehicle(
    station: Station, vehicle_socket: socket.socket
) -> None:
    data, _ = vehicle_socket.recvfrom(4096)
    assert data[0] == 0xFD  # MAVLink 2
    assert data[2] & 0x01  # incompat flag: signed


def test_station_describes_camera_pose_and_runway(station: Station) -> None:
    s = station.get_json("/api/station")
    assert s["source"] == "sim"
    assert len(s["camera"]["camera_matrix"]) == 3
    assert s["camera"]["image_size_wh"] == [1280, 720]
    assert 19.0 < s["camera"]["hfov_deg"] < 21.0
    assert set(s["pose"]["position"]) == {"lat_deg", "lon_deg", "height_m"}
    assert len(s["pose"]["position_runway_m"]) == 3
    assert 0 <= s["runway"]["heading_deg"] < 360


def test_metrics_are_prometheus_text(station: Station) -> None:
    r = httpx.get(station.base + "/metrics")
    assert r.status_code == 200
    names = {m.name for m in text_string_to_metric_families(r.text)}
    assert {
        "runway_tracker_frames",
        "runway_tracker_camera_fps",
        "runway_tracker_track_valid",
    } <= names


def test_openapi_documents_every_route(station: Station) -> None:
    doc = station.get_json("/openapi.json")
    paths = set(doc["paths"])
    expected = {
        "/api/track",
        "/api/track/history",
        "/api/health",
        "/api/station",
        "/api/sessions",
        "/api/sessions/{session_id}/track.csv",
        "/api/sessions/{session_id}/track.geojson",
        "/api/sessions/{session_id}/track.kml",
        "/api/video",
        "/api/video/frame.jpg",
        "/metrics",
        "/api/recording/start",
        "/api/recording/stop",
        "/api/background/reset",
        "/api/uplink/arm",
        "/api/uplink/disarm",
    }
    assert expected <= paths
    for p in expected:
        for op in doc["paths"][p].values():
            assert op.get("summary") or op.get("description"), p


def test_dashboard_is_served(station: Station) -> None:
    r = httpx.get(station.base + "/")
    assert r.status_code == 200 and "Runway Tracker" in r.text
    for asset in ("/app.js", "/style.css"):
        assert httpx.get(station.base + asset).status_code == 200


def test_websocket_pushes_each_update(station: Station) -> None:
    async def collect() -> list[dict[str, Any]]:
        async with websockets.connect(station.ws_base + "/ws/track") as ws:
            return [json.loads(await asyncio.wait_for(ws.recv(), 10)) for _ in range(6)]

    msgs = asyncio.run(collect())
    seqs = [m["seq"] for m in msgs]
    assert all(isinstance(s, int) for s in seqs)
    assert seqs == sorted(seqs) and seqs[-1] > seqs[0]
    assert all("valid" in m and "position_camera_m" in m for m in msgs)


def _mjpeg_frames(url: str, n: int) -> list[np.ndarray]:
    frames: list[np.ndarray] = []
    buf = b""
    with httpx.stream("GET", url, timeout=20) as r:
        assert r.status_code == 200
        assert r.headers["content-type"].startswith("multipart/x-mixed-replace")
        for chunk in r.iter_bytes():
            buf += chunk
            while True:
                start = buf.find(b"\xff\xd8")
                end = buf.find(b"\xff\xd9", start + 2)
                if start < 0 or end < 0:
                    break
                img = cv2.imdecode(np.frombuffer(buf[start : end + 2], np.uint8), cv2.IMREAD_COLOR)
                assert img is not None, "undecodable JPEG in the MJPEG stream"
                frames.append(img)
                buf = buf[end + 2 :]
            if len(frames) >= n:
                return frames
    return frames


def test_mjpeg_stream_yields_decodable_jpegs_with_overlay(station: Station) -> None:
    frames = _mjpeg_frames(station.base + "/api/video", 3)
    assert len(frames) == 3
    for img in frames:
        assert img.shape == (720, 1280, 3)
        top = img[2:20, :, :].reshape(-1, 3).mean(axis=0)
        # the status banner: solid green (valid) or red (invalid), never the sky
        assert (top[1] > 150 and top[2] < 120) or (top[2] > 200 and top[1] < 80)


def test_single_frame_jpeg(station: Station) -> None:
    r = httpx.get(station.base + "/api/video/frame.jpg")
    assert r.status_code == 200 and r.headers["content-type"] == "image/jpeg"
    assert cv2.imdecode(np.frombuffer(r.content, np.uint8), cv2.IMREAD_COLOR) is not None


def test_recording_session_and_exports(station: Station) -> None:
    r = httpx.post(station.base + "/api/recording/start", headers=AUTH)
    assert r.status_code == 200, r.text
    sid = r.json()["result"]["session_id"]
    assert station.get_json("/api/track")["recording_session"] == sid
    wait_until(
        lambda: (
            next(s for s in station.get_json("/api/sessions")["sessions"] if s["id"] == sid)["rows"]
            >= 5
        ),
        30,
        "rows recorded",
    )
    r = httpx.post(station.base + "/api/recording/stop", headers=AUTH)
    assert r.status_code == 200 and r.json()["result"]["session_id"] == sid
    sessions = station.get_json("/api/sessions")
    info = next(s for s in sessions["sessions"] if s["id"] == sid)
    assert info["stopped_utc"] is not None and info["frames"] >= 1
    assert sessions["recording_session"] is None

    r = httpx.get(f"{station.base}/api/sessions/{sid}/track.csv")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    rows = list(csv.DictReader(io.StringIO(r.text)))
    assert len(rows) == info["rows"]
    assert {"seq", "t_capture_s", "valid", "x_cam_m", "lat_deg", "sigma_h_m"} <= set(rows[0])

    r = httpx.get(f"{station.base}/api/sessions/{sid}/track.geojson")
    gj = r.json()
    assert gj["type"] == "FeatureCollection"
    assert gj["features"][0]["geometry"]["type"] == "LineString"
    positioned = [row for row in rows if row["lat_deg"]]
    assert len(gj["features"]) == 1 + len(positioned)

    r = httpx.get(f"{station.base}/api/sessions/{sid}/track.kml")
    root = ET.fromstring(r.content)
    assert root.tag == "{http://www.opengis.net/kml/2.2}kml"


def test_missing_session_is_404(station: Station) -> None:
    for fmt in ("csv", "geojson", "kml"):
        r = httpx.get(f"{station.base}/api/sessions/999999/track.{fmt}")
        assert r.status_code == 404
    assert httpx.get(f"{station.base}/api/sessions/abc/track.csv").status_code == 422


def test_background_reset_and_uplink_arm_disarm(station: Station) -> None:
    r = httpx.post(station.base + "/api/background/reset", headers=AUTH)
    assert r.status_code == 200 and r.json()["result"] == {"background": "reset"}
    r = httpx.post(station.base + "/api/uplink/arm", headers=AUTH)
    assert r.status_code == 200
    assert station.get_json("/api/health")["link"]["armed"] is True
    r = httpx.post(station.base + "/api/uplink/disarm", headers=AUTH)
    assert r.status_code == 200
    assert station.get_json("/api/health")["link"]["armed"] is False


def test_replay_of_a_recorded_session(station: Station, tmp_path: Path) -> None:
    """The session recorded above (with frames) replays through the chain via the CLI."""
    sessions = [s for s in station.get_json("/api/sessions")["sessions"] if s["frames"] > 0]
    assert sessions, "no session with frames (test order: run the whole module)"
    sid = sessions[0]["id"]
    out = tmp_path / "replay.csv"
    db = station.settings.recorder.path
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "service",
            "replay",
            str(sid),
            "--recordings",
            str(db),
            "--out",
            str(out),
            "--no-record",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    rows = list(csv.DictReader(io.StringIO(out.read_text())))
    assert len(rows) == sessions[0]["frames"]
    assert "replayed session" in p.stdout
    # the session carries the chain the station ran (here the simulator's sun), so the replay
    # runs that chain and says nothing about a missing setup
    chain = RecordingReader(db).setup(sid)["chain"]
    assert chain["sun_cam"] is not None and len(chain["sun_cam"]) == 3
    assert station.get_json("/api/health")["sun"]["known"] is True
    assert "without the chain" not in p.stderr


# -- the pure views behind /api/track (no server needed) --------------------------------------


def _snapshot(
    out: TrackOutput | None, *, integrity_ok: bool = True, stalled: bool = False
) -> Snapshot:
    g = None if out is None else guidance_from_track(out, default_station())
    return Snapshot(1, None, out, g, integrity_ok, stalled, 0.0, None, None)


def _confirmed(t_s: float) -> TrackOutput:
    return TrackOutput(
        seq=3,
        t_s=t_s,
        valid=True,
        status=TrackStatus.CONFIRMED,
        pos_cam_m=np.array([2.0, -5.0, 800.0]),
        vel_cam_mps=np.array([0.0, 0.2, -40.0]),
        cov_cam_m2=np.diag([0.1, 0.1, 4.0]),
        protection_level_m=12.0,
    )


@pytest.mark.parametrize(
    ("snap_kw", "now_s", "reason"),
    [
        ({"out": None}, 1.0, "no frame processed yet"),
        ({"out": "ok", "stalled": True}, 10.2, "camera: no frames"),
        ({"out": "ok"}, 11.0, "old"),
        ({"out": "ok", "integrity_ok": False}, 10.1, "integrity"),
        ({"out": "ok"}, 10.1, None),
    ],
    ids=["nothing", "stalled", "stale", "integrity", "valid"],
)
def test_track_view_validity_rules(
    snap_kw: dict[str, Any], now_s: float, reason: str | None
) -> None:
    out = _confirmed(10.0) if snap_kw.pop("out") == "ok" else None
    snap = _snapshot(out, **snap_kw)
    t = track_view(snap, default_station(), now_s=now_s, alert_limit_m=40.0, stale_after_s=0.5)
    assert t.valid is (reason is None)
    assert (t.invalid_reason is None) if reason is None else (reason in (t.invalid_reason or ""))


def test_a_span_refused_for_an_off_centre_fuselage_is_named() -> None:
    # Session 16: without the aircraft model a crabbed aircraft's spans are refused; the
    # operator is told why the track coasts, and a valid track carries no such note.
    coasting = replace(_confirmed(10.0), valid=False, status=TrackStatus.COASTING,
                       refused=REFUSED_OFF_CENTRE)  # fmt: skip
    t = track_view(_snapshot(coasting), default_station(), now_s=10.1, alert_limit_m=40.0,
                   stale_after_s=0.5)  # fmt: skip
    assert not t.valid
    assert t.invalid_reason is not None
    assert t.invalid_reason.startswith("track coasting")
    assert "fuselage stands off the middle of the wing tips" in t.invalid_reason
    assert "chain.fin_arm_m" in t.invalid_reason
    plain = replace(coasting, refused=None)
    t = track_view(_snapshot(plain), default_station(), now_s=10.1, alert_limit_m=40.0,
                   stale_after_s=0.5)  # fmt: skip
    assert t.invalid_reason == "track coasting"


def test_vehicle_gps_comes_from_the_uplink_downlink() -> None:
    pos = VehiclePosition("GLOBAL_POSITION_INT", 35.1, 128.9, 120.0, t_s=99.0)
    status = UplinkStatus(
        armed=False,
        sending=False,
        gate_verdict="disarmed",
        link_ok=True,
        signing=True,
        vehicle_heartbeat_age_s=0.1,
        unsigned_heartbeat_age_s=None,
        vehicle_system_status=4,
        link_losses=0,
        vehicle_global_position=pos,
    )
    g = vehicle_gps(status, geoid_separation_m=26.0, now_s=100.0)
    assert g is not None and (g.lat_deg, g.alt_m, g.alt_ellipsoid_m) == (35.1, 120.0, 146.0)
    assert vehicle_gps(status, 26.0, now_s=110.0) is None  # stale telemetry is not shown
    assert vehicle_gps(None, 26.0, 0.0) is None
    # When the station feeds the autopilot's GPS1, only an independent GPS2 is a cross-check.
    assert vehicle_gps(status, 26.0, now_s=100.0, station_feeds_gps1=True) is None
    gps2 = VehiclePosition("GPS2_RAW", 35.2, 128.8, 110.0, t_s=99.5)
    status2 = replace(status, vehicle_gps2=gps2)
    g2 = vehicle_gps(status2, 26.0, now_s=100.0, station_feeds_gps1=True)
    assert g2 is not None and g2.lat_deg == 35.2
    snap = _snapshot(_confirmed(10.0))
    t = track_view(
        snap, default_station(), now_s=10.1, alert_limit_m=40.0, stale_after_s=0.5, vehicle_gps=g
    )
    assert t.vehicle_gps == g and t.vehicle_gps_difference_m is not None
