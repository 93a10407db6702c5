"""`runway-tracker serve`: the station (REST, websocket, MJPEG, dashboard, recorder, uplink).

    runway-tracker serve                          # simulated camera, http://127.0.0.1:8080
    runway-tracker serve --config station.yaml    # a real camera, station and uplink
    runway-tracker serve --validate-config station.yaml   # check a file, start nothing

Precedence: command-line options > environment (RUNWAY_TRACKER_*) > the config file >
defaults. Bad settings exit 2 with the field, its allowed range and what was given.
"""

from __future__ import annotations

import argparse
import logging
import os
from pathlib import Path
from typing import Any

from service.adapters.live import redact
from service.errors import InputError
from service.guidance.settings import PROFILES
from service.settings import Settings, load_settings, source_kind

log = logging.getLogger(__name__)


def register(subparsers: Any) -> None:
    p: argparse.ArgumentParser = subparsers.add_parser(
        "serve",
        help="run the station: REST + websocket + MJPEG + dashboard + recorder + uplink",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--config", type=Path, help="station settings YAML (default: built-in)")
    p.add_argument(
        "--validate-config",
        type=Path,
        metavar="FILE",
        help="check FILE (with the environment's overrides) and exit without starting",
    )
    p.add_argument("--host", help="bind address (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, help="HTTP port (default 8080)")
    p.add_argument(
        "--source",
        help="camera: 'sim', a video file, an image folder, a V4L2 "
        "index or an rtsp:// / http:// URL",
    )
    p.add_argument("--camera", type=Path, help="camera intrinsics file (for a real source)")
    p.add_argument("--station", type=Path, help="station file (camera pose + runway)")
    p.add_argument("--wingspan", type=float, help="wingspan of the aircraft, metres")
    p.add_argument("--recordings", type=Path, help="SQLite file of recorded sessions")
    p.add_argument("--no-record", action="store_true", help="do not record sessions")
    p.add_argument(
        "--mavlink",
        action="append",
        metavar="URI",
        help="MAVLink link (mavutil URI: udpout:HOST:PORT, udpin:, tcp:, DEVICE:BAUD); repeat",
    )
    p.add_argument(
        "--uplink", metavar="PROFILE[,PROFILE]", help="uplink profiles: " + ", ".join(PROFILES)
    )
    p.add_argument(
        "--signing-key-file", type=Path, help="MAVLink 2 signing key (64 hex characters)"
    )
    p.add_argument(
        "--arm-uplink", action="store_true", help="arm the uplink as soon as guidance is valid"
    )
    p.add_argument("--log-level", default="warning", help="uvicorn log level (default warning)")
    p.set_defaults(func=run)


def cli_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """The options given on the command line, nested like the settings file."""
    o: dict[str, Any] = {}

    def put(section: str, key: str, value: Any) -> None:
        if value is not None:
            o.setdefault(section, {})[key] = value

    put("server", "host", args.host)
    put("server", "port", args.port)
    put("camera", "source", args.source)
    put("camera", "camera_file", None if args.camera is None else str(args.camera))
    put("chain", "wingspan_m", args.wingspan)
    put("recorder", "path", None if args.recordings is None else str(args.recordings))
    if args.no_record:
        put("recorder", "enabled", False)
    if args.station is not None:
        o["station_file"] = str(args.station)
    put("mavlink", "urls", args.mavlink)
    if args.uplink is not None:
        put("mavlink", "profiles", [p.strip() for p in args.uplink.split(",") if p.strip()])
    if args.signing_key_file is not None:
        put("mavlink", "signing_key_file", str(args.signing_key_file))
    if args.arm_uplink:
        put("mavlink", "arm_on_valid", True)
    return o


def describe(settings: Settings) -> str:
    s = settings.server
    token = "set" if settings.control_token() else "none (control routes refused)"
    links = ", ".join(settings.mavlink.urls) or "none"
    rec = str(settings.recorder.path) if settings.recorder.enabled else "off"
    return (
        f"camera {redact(settings.camera.source)} ({source_kind(settings.camera.source)}), "
        f"bind {s.host}:{s.port}, token {token}, mavlink {links}, recorder {rec}"
    )


def run(args: argparse.Namespace) -> int:
    # Imported here so that `--help` and `--validate-config` stay quick; PLC0415 is a lint
    # about import placement only.
    import uvicorn  # noqa: PLC0415

    from service.api.app import create_app  # noqa: PLC0415
    from service.api.wiring import camera_setup, open_station  # noqa: PLC0415

    overrides = cli_overrides(args)
    if args.validate_config is not None:
        settings = load_settings(args.validate_config, os.environ, overrides)
        setup = camera_setup(settings)
        print(f"config OK: {args.validate_config}: {describe(settings)}")
        print(
            f"  camera {setup.camera.image_size_wh[0]}x{setup.camera.image_size_wh[1]}, "
            f"HFOV {setup.camera.hfov_deg:.2f} deg, wingspan {setup.wingspan_m} m, "
            f"station '{setup.station.name}'"
        )
        return 0
    settings = load_settings(args.config, os.environ, overrides)
    if settings.server.host not in ("127.0.0.1", "::1", "localhost"):
        log.warning("binding %s: the API is reachable from the network", settings.server.host)
    setup = camera_setup(settings)  # bad camera/station files fail here, before binding
    app = create_app(settings, open_parts=lambda s: open_station(s, setup))
    print(
        f"Runway Tracker station on http://{_url_host(settings.server.host)}:"
        f"{settings.server.port}  ({describe(settings)})",
        flush=True,
    )
    config = uvicorn.Config(
        app,
        host=settings.server.host,
        port=settings.server.port,
        log_level=args.log_level,
        lifespan="on",
        access_log=False,
        server_header=False,
    )
    server = uvicorn.Server(config)
    try:
        server.run()
    except SystemExit as exc:  # uvicorn exits when the port is taken
        raise InputError(
            f"cannot serve on {settings.server.host}:{settings.server.port} (see the log above)"
        ) from exc
    if not server.started:
        raise InputError(
            f"the station did not start on {settings.server.host}:{settings.server.port} "
            "(see the log above)"
        )
    return 0


def _url_host(host: str) -> str:
    return f"[{host}]" if ":" in host else host
