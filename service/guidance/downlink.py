"""What the vehicle tells the station, folded into one immutable VehicleState (pure).

`apply_message(state, msg, now_s, utc_now_s)` takes a decoded pymavlink message that the link
adapter has already authenticated and returns the new state. Times t_s are on the station
clock at receipt; utc_now_s is the station's UTC (for the SYSTEM_TIME clock offset).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from service.guidance.encode import VehicleLocal
from service.guidance.link_status import (
    VehicleAltitude,
    VehicleAttitude,
    VehiclePosition,
)

# pymavlink's MAV_AUTOPILOT_INVALID: a heartbeat from a GCS, camera or companion component.
MAV_AUTOPILOT_INVALID = 8
_DEG_E7 = 1e-7
_MM = 1e-3
_CM = 1e-2


@dataclass(frozen=True, slots=True)
class VehicleState:
    heartbeat_t_s: float | None = None
    system_status: int | None = None
    global_position: VehiclePosition | None = None
    gps: VehiclePosition | None = None
    gps2: VehiclePosition | None = None
    attitude: VehicleAttitude | None = None
    altitude: VehicleAltitude | None = None
    local_ned: VehicleLocal | None = None
    time_offset_s: float | None = None


def apply_message(s: VehicleState, msg: Any, now_s: float, utc_now_s: float) -> VehicleState:
    """Fold one authenticated message from the vehicle into the state (unknown types: as is)."""
    kind = msg.get_type()
    if kind == "HEARTBEAT":
        if int(msg.autopilot) == MAV_AUTOPILOT_INVALID:
            return s
        return replace(s, heartbeat_t_s=now_s, system_status=int(msg.system_status))
    if kind == "GLOBAL_POSITION_INT":
        pos = VehiclePosition(
            source=kind,
            lat_deg=msg.lat * _DEG_E7,
            lon_deg=msg.lon * _DEG_E7,
            alt_msl_m=msg.alt * _MM,
            relative_alt_m=msg.relative_alt * _MM,
            vel_ned_mps=(msg.vx * _CM, msg.vy * _CM, msg.vz * _CM),
            t_s=now_s,
        )
        s = replace(s, global_position=pos)
        if s.altitude is None or s.altitude.alt_terrain_m is None:  # no ALTITUDE stream
            alt = VehicleAltitude(
                alt_msl_m=pos.alt_msl_m,
                alt_relative_m=msg.relative_alt * _MM,
                alt_terrain_m=None,
                bottom_clearance_m=None,
                t_s=now_s,
            )
            s = replace(s, altitude=alt)
        return s
    if kind in ("GPS_RAW_INT", "GPS2_RAW"):
        h_acc_mm = int(getattr(msg, "h_acc", 0) or 0)
        pos = VehiclePosition(
            source=kind,
            lat_deg=msg.lat * _DEG_E7,
            lon_deg=msg.lon * _DEG_E7,
            alt_msl_m=msg.alt * _MM,
            fix_type=int(msg.fix_type),
            satellites_visible=int(msg.satellites_visible),
            eph_m=h_acc_mm * _MM if h_acc_mm else None,
            t_s=now_s,
        )
        return replace(s, gps2=pos) if kind == "GPS2_RAW" else replace(s, gps=pos)
    if kind == "ATTITUDE":
        att = VehicleAttitude(
            roll_rad=float(msg.roll), pitch_rad=float(msg.pitch), yaw_rad=float(msg.yaw), t_s=now_s
        )
        return replace(s, attitude=att)
    if kind == "ALTITUDE":
        terrain = float(msg.altitude_terrain)
        clearance = float(msg.bottom_clearance)
        alt = VehicleAltitude(
            alt_msl_m=float(msg.altitude_amsl),
            alt_relative_m=float(msg.altitude_relative),
            # below -1000 m is the message's "unknown"; NaN likewise
            alt_terrain_m=terrain if math.isfinite(terrain) and terrain > -1000 else None,
            bottom_clearance_m=clearance if math.isfinite(clearance) and clearance >= 0 else None,
            t_s=now_s,
        )
        return replace(s, altitude=alt)
    if kind == "LOCAL_POSITION_NED":
        local = VehicleLocal(pos_ned_m=np.array([msg.x, msg.y, msg.z], dtype=np.float64), t_s=now_s)
        return replace(s, local_ned=local)
    if kind == "SYSTEM_TIME" and msg.time_unix_usec > 0:
        return replace(s, time_offset_s=msg.time_unix_usec * 1e-6 - utc_now_s)
    return s
