"""Start the real station for tests: the real app under real uvicorn on a loopback port.

`running_station(settings)` runs uvicorn in a thread of the test process (fast, and the test
can look inside); `serve_subprocess(args)` runs the real `runway-tracker serve` command.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import uvicorn

from service.api.app import create_app
from service.settings import Settings

TOKEN = "test-token-0123456789abcdef"
STARTUP_TIMEOUT_S = 60.0


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Station:
    base: str
    port: int
    settings: Settings
    server: uvicorn.Server | None = None

    @property
    def ws_base(self) -> str:
        return self.base.replace("http://", "ws://")

    def get_json(self, path: str) -> Any:
        with urllib.request.urlopen(self.base + path, timeout=10) as r:
            return json.loads(r.read())


def make_settings(tmp: Path, **sections: dict[str, Any]) -> Settings:
    doc: dict[str, Any] = {
        "server": {"port": free_port(), "token": TOKEN},
        "recorder": {"path": str(tmp / "rec.sqlite")},
    }
    for k, v in sections.items():
        doc[k] = {**doc.get(k, {}), **v}
    return Settings.model_validate(doc)


def wait_until(pred: Any, timeout_s: float, what: str, poll_s: float = 0.1) -> Any:
    end = time.monotonic() + timeout_s
    last: Any = None
    while time.monotonic() < end:
        with contextlib.suppress(OSError, urllib.error.URLError, ValueError, KeyError):
            last = pred()
            if last:
                return last
        time.sleep(poll_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what} (last: {last!r})")


@contextlib.contextmanager
def running_station(settings: Settings) -> Iterator[Station]:
    app = create_app(settings)
    config = uvicorn.Config(
        app,
        host=settings.server.host,
        port=settings.server.port,
        log_level="warning",
        lifespan="on",
        access_log=False,
    )
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, name="uvicorn-test", daemon=True)
    thread.start()
    st = Station(f"http://127.0.0.1:{settings.server.port}", settings.server.port, settings, server)
    try:
        wait_until(lambda: server.started, STARTUP_TIMEOUT_S, "uvicorn to start")
        wait_until(
            lambda: st.get_json("/api/track")["seq"] is not None,
            STARTUP_TIMEOUT_S,
            "the first processed frame",
        )
        yield st
    finally:
        server.should_exit = True
        thread.join(30)


@contextlib.contextmanager
def serve_subprocess(
    args: list[str], port: int, cwd: Path, env: dict[str, str] | None = None
) -> Iterator[subprocess.Popen[str]]:
    full_env = {**os.environ, **(env or {})}
    proc = subprocess.Popen(
        [sys.executable, "-m", "service", "serve", "--port", str(port), *args],
        cwd=cwd,
        env=full_env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        base = f"http://127.0.0.1:{port}"

        def up() -> bool:
            if proc.poll() is not None:
                out = proc.stdout.read() if proc.stdout else ""
                raise AssertionError(f"serve exited with {proc.returncode}: {out}")
            with urllib.request.urlopen(base + "/api/track", timeout=5) as r:
                return json.loads(r.read())["seq"] is not None

        wait_until(up, STARTUP_TIMEOUT_S, "runway-tracker serve to process its first frame")
        yield proc
    finally:
        proc.terminate()
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
