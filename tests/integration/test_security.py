"""Access control against the real station under uvicorn: tokens on every control route,
Origin and token checks at the websocket handshake, CORS allowlist, body limits, loopback bind."""

from __future__ import annotations

import asyncio
import http.client
import json
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
import websockets
from websockets.exceptions import InvalidStatus

from service.settings import Settings, load_settings
from tests.e2e.station_server import (
    TOKEN,
    Station,
    free_port,
    make_settings,
    running_station,
    serve_subprocess,
)

CONTROL = [
    "/api/recording/start",
    "/api/recording/stop",
    "/api/background/reset",
    "/api/uplink/arm",
    "/api/uplink/disarm",
]
ALLOWED_ORIGIN = "http://dashboard.example:9000"


@pytest.fixture(scope="module")
def station(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Station]:
    settings = make_settings(
        tmp_path_factory.mktemp("sec"),
        server={"cors_origins": [ALLOWED_ORIGIN], "max_body_bytes": 2048},
    )
    with running_station(settings) as st:
        yield st


@pytest.fixture(scope="module")
def open_station(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Station]:
    """A station with no token configured at all."""
    tmp = tmp_path_factory.mktemp("notoken")
    doc = make_settings(tmp).model_dump(mode="json")
    doc["server"]["token"] = None
    with running_station(Settings.model_validate(doc)) as st:
        yield st


@pytest.mark.parametrize("path", CONTROL)
def test_control_route_without_token_is_401(station: Station, path: str) -> None:
    r = httpx.post(station.base + path)
    assert r.status_code == 401
    assert r.headers["www-authenticate"] == "Bearer"


@pytest.mark.parametrize("path", CONTROL)
@pytest.mark.parametrize(
    "header", ["Bearer wrong-token-0123456789", f"Basic {TOKEN}", "Bearer", f"bearer {TOKEN}x"]
)
def test_control_route_with_bad_credentials_is_refused(
    station: Station, path: str, header: str
) -> None:
    r = httpx.post(station.base + path, headers={"Authorization": header})
    assert r.status_code in (401, 403)


@pytest.mark.parametrize("path", CONTROL)
def test_no_token_configured_refuses_every_control_route(open_station: Station, path: str) -> None:
    for headers in ({}, {"Authorization": f"Bearer {TOKEN}"}):
        r = httpx.post(open_station.base + path, headers=headers)
        assert r.status_code == 403
        assert "no token configured" in r.json()["detail"]


def test_right_token_is_accepted(station: Station) -> None:
    r = httpx.post(
        station.base + "/api/background/reset", headers={"Authorization": f"Bearer {TOKEN}"}
    )
    assert r.status_code == 200


def _ws_status(url: str, headers: dict[str, str]) -> int:
    async def go() -> int:
        try:
            async with websockets.connect(url, additional_headers=headers) as ws:
                await asyncio.wait_for(ws.recv(), 10)
                return 101
        except InvalidStatus as exc:
            return int(exc.response.status_code)

    return asyncio.run(go())


def test_cross_origin_websocket_is_refused(station: Station) -> None:
    url = station.ws_base + "/ws/track"
    assert _ws_status(url, {"Origin": "http://evil.example"}) == 403
    assert _ws_status(url, {"Origin": f"http://127.0.0.1:{station.port + 1}"}) == 403
    assert _ws_status(url, {"Origin": "null"}) == 403


def test_same_origin_and_allowlisted_websocket_are_accepted(station: Station) -> None:
    url = station.ws_base + "/ws/track"
    assert _ws_status(url, {"Origin": f"http://127.0.0.1:{station.port}"}) == 101
    assert _ws_status(url, {"Origin": ALLOWED_ORIGIN}) == 101
    assert _ws_status(url, {}) == 101  # not a browser: no Origin


def test_websocket_checks_the_token_at_the_handshake(station: Station) -> None:
    url = station.ws_base + "/ws/track"
    assert _ws_status(url + "?token=wrong-token-0123456789", {}) == 403
    assert _ws_status(url, {"Authorization": "Bearer wrong-token-0123456789"}) == 403
    assert _ws_status(url + f"?token={TOKEN}", {}) == 101


def test_protected_streams_need_the_token(tmp_path: Path) -> None:
    settings = make_settings(tmp_path, server={"protect_streams": True})
    with running_station(settings) as st:
        url = st.ws_base + "/ws/track"
        assert _ws_status(url, {}) == 403
        assert _ws_status(url + f"?token={TOKEN}", {}) == 101
        assert httpx.get(st.base + "/api/video/frame.jpg").status_code == 403
        r = httpx.get(st.base + f"/api/video/frame.jpg?token={TOKEN}")
        assert r.status_code == 200


def test_cross_origin_video_is_refused(station: Station) -> None:
    r = httpx.get(station.base + "/api/video/frame.jpg", headers={"Origin": "http://evil.example"})
    assert r.status_code == 403
    with httpx.stream(
        "GET", station.base + "/api/video", headers={"Origin": "http://evil.example"}
    ) as r:
        assert r.status_code == 403


def test_cors_is_an_explicit_allowlist(station: Station) -> None:
    pre = {
        "Access-Control-Request-Method": "POST",
        "Access-Control-Request-Headers": "authorization",
    }
    ok = httpx.options(
        station.base + "/api/background/reset", headers={"Origin": ALLOWED_ORIGIN, **pre}
    )
    assert ok.headers.get("access-control-allow-origin") == ALLOWED_ORIGIN
    bad = httpx.options(
        station.base + "/api/background/reset", headers={"Origin": "http://evil.example", **pre}
    )
    assert "access-control-allow-origin" not in bad.headers
    r = httpx.get(station.base + "/api/track", headers={"Origin": "http://evil.example"})
    assert "access-control-allow-origin" not in r.headers


def test_cors_wildcard_is_refused_in_settings() -> None:
    with pytest.raises(Exception, match="cors_origins"):
        load_settings(None, {"RUNWAY_TRACKER_SERVER__CORS_ORIGINS": '["*"]'})


def test_oversized_body_is_413(station: Station) -> None:
    headers = {"Authorization": f"Bearer {TOKEN}", "Content-Type": "application/json"}
    body = json.dumps({"pad": "x" * 5000})
    for path in CONTROL:
        r = httpx.post(station.base + path, content=body, headers=headers)
        assert r.status_code == 413, path
    # without a token the body limit answers first, too: nothing large is ever read
    r = httpx.post(station.base + CONTROL[0], content=body)
    assert r.status_code == 413


def test_oversized_chunked_body_is_413(station: Station) -> None:
    """No Content-Length: the streamed bytes are counted."""
    conn = http.client.HTTPConnection("127.0.0.1", station.port, timeout=10)
    conn.putrequest("POST", "/api/background/reset")
    conn.putheader("Authorization", f"Bearer {TOKEN}")
    conn.putheader("Transfer-Encoding", "chunked")
    conn.endheaders()
    try:
        for _ in range(4):
            conn.send(b"400\r\n" + b"y" * 1024 + b"\r\n")
        conn.send(b"0\r\n\r\n")
    except (BrokenPipeError, ConnectionResetError):
        pass  # the server may answer 413 and close before the last chunks are sent
    assert conn.getresponse().status == 413
    conn.close()


def test_default_settings_bind_loopback_only() -> None:
    assert Settings().server.host == "127.0.0.1"
    assert load_settings(None, {}).server.host == "127.0.0.1"


def _listening_addresses(port: int) -> set[str]:
    """Local addresses with a LISTEN socket on port, from /proc/net/tcp{,6}."""
    found: set[str] = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local, state = line.split()[1], line.split()[3]
            addr, p = local.split(":")
            if int(p, 16) == port and state == "0A":
                found.add(addr)
    return found


def test_serve_binds_loopback_by_default(tmp_path: Path) -> None:
    port = free_port()
    cfg = tmp_path / "station.yaml"
    cfg.write_text(f"recorder:\n  path: {tmp_path / 'rec.sqlite'}\n", encoding="utf-8")
    with serve_subprocess(["--config", str(cfg)], port, tmp_path):
        addrs = _listening_addresses(port)
        assert addrs == {"0100007F"}, addrs  # 127.0.0.1, nothing else
        non_loopback = _non_loopback_ip()
        if non_loopback is not None:
            with pytest.raises(OSError):
                socket.create_connection((non_loopback, port), timeout=2).close()


def _non_loopback_ip() -> str | None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect(("192.0.2.1", 9))  # TEST-NET-1: no packet is sent by a UDP connect
            ip = str(s.getsockname()[0])
        except OSError:
            return None
    return None if ip.startswith("127.") else ip


def test_serve_refuses_a_token_too_short(tmp_path: Path) -> None:
    cfg = tmp_path / "empty.yaml"
    cfg.write_text("", encoding="utf-8")
    p = subprocess.run(
        [sys.executable, "-m", "service", "serve", "--validate-config", str(cfg)],
        capture_output=True,
        text=True,
        env={"RUNWAY_TRACKER_TOKEN": "short", "PATH": "/usr/bin:/bin"},
        timeout=60,
    )
    assert p.returncode == 2
    assert "server.token" in p.stderr and "16" in p.stderr
