"""Pure conversions from the worker's Snapshot to the API's JSON models (no I/O, no clock).

The time of the answer (`now_s`, station monotonic clock) is a parameter, so `age_s` and the
staleness rule are testable: a track older than `stale_after_s` is reported invalid.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from calibration.station import (
    GeodeticPoint,
    Station,
    camera_angles_deg,
    camera_to_runway,
    geodetic_to_enu,
)
from service.api import schemas
from service.guidance.compute import Guidance
from service.runtime import Snapshot
from service.tracking.output import REFUSED_OFF_CENTRE, FloatArray, TrackStatus


def _fin(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def _vec(a: FloatArray | None) -> list[float] | None:
    if a is None:
        return None
    v = np.asarray(a, dtype=np.float64).reshape(-1)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        return None
    return [float(c) for c in v]


def localizer_deviation_deg(g: Guidance, station: Station) -> float | None:
    """Angle of the aircraft right of the centreline, seen from the runway's far end (where a
    localizer antenna stands); positive right, degrees."""
    along = g.distance_to_threshold_m + station.runway.length_m
    if not (math.isfinite(along) and math.isfinite(g.cross_track_m)) or along <= 0:
        return None
    return math.degrees(math.atan2(g.cross_track_m, along))


def _geodetic(g: Guidance) -> schemas.Geodetic | None:
    vals = (g.lat_deg, g.lon_deg, g.alt_msl_m, g.alt_ellipsoid_m)
    if not all(math.isfinite(v) for v in vals):
        return None
    return schemas.Geodetic(
        lat_deg=g.lat_deg, lon_deg=g.lon_deg, alt_m=g.alt_msl_m, alt_ellipsoid_m=g.alt_ellipsoid_m
    )


def _approach(g: Guidance, station: Station) -> schemas.Approach:
    return schemas.Approach(
        cross_track_m=_fin(g.cross_track_m),
        localizer_deviation_deg=_fin(localizer_deviation_deg(g, station)),
        glide_path_deviation_m=_fin(g.glide_path_deviation_m),
        glide_path_deviation_deg=_fin(g.glide_path_deviation_deg),
        distance_to_threshold_m=_fin(g.distance_to_threshold_m),
        height_above_threshold_m=_fin(g.height_above_threshold_m),
        groundspeed_mps=_fin(g.groundspeed_mps),
        course_deg=_fin(g.course_deg),
        time_to_threshold_s=_fin(g.time_to_threshold_s),
    )


# Said beside the reason when this frame's span was refused for its fuselage standing off the
# tips' midpoint (TrackOutput.refused): the operator learns why the track holds no range.
OFF_CENTRE_NOTE = (
    "span refused: the fuselage stands off the middle of the wing tips (a crab, which needs "
    "the aircraft model chain.fin_arm_m to be measured, or a tip on something else)"
)


def invalid_reason(snap: Snapshot, age_s: float | None, stale_after_s: float) -> str | None:
    reason = _invalid_reason(snap, age_s, stale_after_s)
    out = snap.out
    if reason is not None and out is not None and out.refused == REFUSED_OFF_CENTRE:
        return f"{reason}; {OFF_CENTRE_NOTE}"
    return reason


def _invalid_reason(snap: Snapshot, age_s: float | None, stale_after_s: float) -> str | None:
    out = snap.out
    if snap.camera_stalled:
        return "camera: no frames" + (f" ({snap.error})" if snap.error else "")
    if out is None:
        return "no frame processed yet"
    if age_s is not None and age_s > stale_after_s:
        return f"track is {age_s:.2f} s old (limit {stale_after_s:.2f} s)"
    if out.pos_cam_m is None:
        return "no aircraft tracked"
    if out.status != TrackStatus.CONFIRMED:
        return f"track {out.status}"
    if not snap.integrity_ok:
        return "integrity: protection level above the alert limit"
    if snap.guidance is None or not snap.guidance.valid:
        return "guidance not valid"
    return None


def track_view(
    snap: Snapshot,
    station: Station,
    *,
    now_s: float,
    alert_limit_m: float,
    stale_after_s: float,
    vehicle_gps: schemas.Geodetic | None = None,
) -> schemas.Track:
    out, g = snap.out, snap.guidance
    age = None if out is None else max(0.0, now_s - out.t_s)
    reason = invalid_reason(snap, age, stale_after_s)
    meas = None
    if out is not None and out.measurement is not None:
        m = out.measurement
        tips = np.asarray(m.tips_uv, dtype=np.float64)
        if tips.shape == (2, 2) and np.all(np.isfinite(tips)) and math.isfinite(m.span_px):
            meas = schemas.Measurement(
                tips_uv=[[float(t[0]), float(t[1])] for t in tips],
                span_px=float(m.span_px),
                quality=float(m.quality) if math.isfinite(m.quality) else 0.0,
                meas_range_m=None
                if out.fix is None or out.fix.bearing_only
                else _fin(out.fix.range_m),
            )
    acc = None
    if g is not None:
        acc = schemas.Accuracy(
            sigma_h_m=_fin(g.sigma_h_m),
            sigma_v_m=_fin(g.sigma_v_m),
            sigma_range_m=_fin(g.sigma_range_m),
            sigma_speed_mps=_fin(g.sigma_speed_mps),
        )
    geo = None if g is None else _geodetic(g)
    diff = None
    if geo is not None and vehicle_gps is not None and g is not None:
        diff = _gps_difference_m(g, vehicle_gps, station)
    return schemas.Track(
        valid=reason is None,
        invalid_reason=reason,
        status=str(out.status) if out is not None else str(TrackStatus.SEARCHING),
        seq=None if out is None else out.seq,
        t_capture_s=None if out is None else out.t_s,
        age_s=age,
        range_m=None if out is None else _fin(out.range_m),
        position_camera_m=None if out is None else _vec(out.pos_cam_m),
        velocity_camera_mps=None if out is None else _vec(out.vel_cam_mps),
        position_runway_m=None if g is None else _vec(g.pos_rwy_m),
        velocity_runway_mps=None if g is None else _vec(g.vel_rwy_mps),
        position_geodetic=geo,
        velocity_ned_mps=None if g is None else _vec(g.vel_ned_mps),
        accuracy=acc,
        protection_level_m=None if out is None else _fin(out.protection_level_m),
        alert_limit_m=alert_limit_m,
        integrity_ok=snap.integrity_ok,
        approach=None if g is None else _approach(g, station),
        measurement=meas,
        gate_xyxy=None if out is None or out.gate_xyxy is None else list(out.gate_xyxy),
        camera_stalled=snap.camera_stalled,
        recording_session=snap.recording_session,
        vehicle_gps=vehicle_gps,
        vehicle_gps_difference_m=diff,
    )


def _gps_difference_m(g: Guidance, gps: schemas.Geodetic, station: Station) -> float | None:
    here = GeodeticPoint(
        lat_deg=g.lat_deg, lon_deg=g.lon_deg, height_m=max(-500.0, min(10000.0, g.alt_ellipsoid_m))
    )
    enu = geodetic_to_enu(
        here, np.array([gps.lat_deg, gps.lon_deg, gps.alt_ellipsoid_m], dtype=np.float64)
    )
    d = float(np.linalg.norm(enu))
    return d if math.isfinite(d) else None


def history_point(snap: Snapshot) -> schemas.HistoryPoint | None:
    out, g = snap.out, snap.guidance
    if out is None:
        return None
    return schemas.HistoryPoint(
        seq=out.seq,
        t_capture_s=out.t_s,
        valid=bool(out.valid and g is not None and g.valid and snap.integrity_ok),
        status=str(out.status),
        range_m=_fin(out.range_m),
        position_runway_m=None if g is None else _vec(g.pos_rwy_m),
        position_geodetic=None if g is None else _geodetic(g),
    )


def station_view(
    station: Station, cam: Any, *, source_kind: str, alert_limit_m: float, wingspan_m: float
) -> schemas.StationInfo:
    az, el, roll = camera_angles_deg(station.camera_pose.r_enu_cam)
    return schemas.StationInfo(
        name=station.name,
        camera={
            "camera_matrix": np.asarray(cam.camera_matrix).tolist(),
            "dist_coeffs": np.asarray(cam.dist_coeffs).tolist(),
            "image_size_wh": list(cam.image_size_wh),
            "hfov_deg": cam.hfov_deg,
            "vfov_deg": cam.vfov_deg,
        },
        pose={
            "position": station.camera_pose.position.model_dump(),
            "position_runway_m": [
                float(c) for c in camera_to_runway(station, np.zeros(3, dtype=np.float64))
            ],
            "azimuth_deg": az,
            "elevation_deg": el,
            "roll_deg": roll,
            "rotation_enu_from_camera": station.camera_pose.rotation_enu_from_camera,
        },
        runway=station.runway.model_dump(),
        geoid_separation_m=station.geoid_separation_m,
        source=source_kind,
        alert_limit_m=alert_limit_m,
        wingspan_m=wingspan_m,
    )
