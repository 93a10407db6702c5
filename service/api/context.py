"""What the routes share: one StationContext per app, kept on `app.state.station`.

Built by the app's lifespan (never at import), so two apps in one process (tests) are
independent.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np
from fastapi import HTTPException, Request, WebSocket, status

from calibration.camera_file import CameraIntrinsics
from calibration.station import Station
from service.adapters.recorder import RecordingReader
from service.api import schemas
from service.api.hub import Hub
from service.api.view import track_view
from service.runtime import Runtime, Snapshot
from service.settings import Settings


@dataclass
class StationContext:
    settings: Settings
    runtime: Runtime
    station: Station
    camera: CameraIntrinsics
    source_kind: str
    hub: Hub
    reader: RecordingReader | None
    clock: Callable[[], float] = time.monotonic
    extras: dict[str, Any] = field(default_factory=dict)

    @property
    def token(self) -> str | None:
        return self.settings.control_token()

    def track(self, snap: Snapshot | None = None) -> schemas.Track:
        s = snap if snap is not None else self.runtime.snapshot()
        return track_view(
            s,
            self.station,
            now_s=self.clock(),
            alert_limit_m=self.settings.chain.alert_limit_m,
            stale_after_s=self.settings.server.stale_after_s,
            vehicle_gps=vehicle_gps(
                None if self.runtime.uplink is None else self.runtime.uplink.status(),
                self.station.geoid_separation_m,
                self.clock(),
                station_feeds_gps1="gps_input" in self.settings.mavlink.profiles,
            ),
        )


def get_ctx(request: Request) -> StationContext:
    ctx = getattr(request.app.state, "station", None)
    if not isinstance(ctx, StationContext):
        raise HTTPException(status.HTTP_503_SERVICE_UNAVAILABLE, "station not started")
    return ctx


def ws_ctx(ws: WebSocket) -> StationContext | None:
    ctx = getattr(ws.app.state, "station", None)
    return ctx if isinstance(ctx, StationContext) else None


def jsonable(obj: Any) -> Any:
    """Dataclasses, enums, numpy and paths -> JSON types; NaN/inf -> None; secrets dropped."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {
            f.name: jsonable(getattr(obj, f.name))
            for f in dataclasses.fields(obj)
            if "key" not in f.name.lower() or f.name.endswith("_file")
        }
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple | set):
        return [jsonable(v) for v in obj]
    if isinstance(obj, Enum):
        return jsonable(obj.value)
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return jsonable(obj.item())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, bool | int | str) or obj is None:
        return obj
    if isinstance(obj, Path):
        return str(obj)
    return str(obj)


def vehicle_gps(
    uplink_status: Any,
    geoid_separation_m: float,
    now_s: float,
    max_age_s: float = 3.0,
    *,
    station_feeds_gps1: bool = False,
) -> schemas.Geodetic | None:
    """The aircraft's own position from the uplink's downlink, when one newer than max_age_s
    was received: GPS2_RAW first, then GLOBAL_POSITION_INT, then GPS_RAW_INT.

    With the gps_input profile the autopilot's GPS1 (GPS_RAW_INT) and its fused estimate
    (GLOBAL_POSITION_INT) are fed by this station, so comparing them with the camera track
    would be circular: then only the vehicle's second receiver (GPS2_RAW) is used.
    """
    if uplink_status is None:
        return None
    names = (
        ("vehicle_gps2",)
        if station_feeds_gps1
        else (
            "vehicle_gps2",
            "vehicle_global_position",
            "vehicle_gps",
        )
    )
    for name in names:
        p = getattr(uplink_status, name, None)
        if p is None:
            continue
        vals = (p.lat_deg, p.lon_deg, p.alt_msl_m, p.t_s)
        if not all(isinstance(v, int | float) and math.isfinite(v) for v in vals):
            continue
        if now_s - float(p.t_s) > max_age_s:
            continue
        return schemas.Geodetic(
            lat_deg=float(p.lat_deg),
            lon_deg=float(p.lon_deg),
            alt_m=float(p.alt_msl_m),
            alt_ellipsoid_m=float(p.alt_msl_m) + geoid_separation_m,
        )
    return None
