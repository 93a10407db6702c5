"""Response and request models of the station API (they are its OpenAPI schema).

Units are in the names; positions are metres, angles degrees (at the edge), times seconds.
Frames: camera (x right, y down, z forward), runway (x along the landing direction, y left,
z up, origin at the threshold centre), geodetic WGS84 (alt_m above mean sea level).
"""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field

Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]
Vec2 = Annotated[list[float], Field(min_length=2, max_length=2)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid")


class Geodetic(_Model):
    lat_deg: float = Field(description="WGS84 latitude, degrees")
    lon_deg: float = Field(description="WGS84 longitude, degrees")
    alt_m: float = Field(description="altitude above mean sea level, m")
    alt_ellipsoid_m: float = Field(description="height above the WGS84 ellipsoid, m")


class Accuracy(_Model):
    sigma_h_m: float | None = Field(description="horizontal 1-sigma (DRMS), m")
    sigma_v_m: float | None = Field(description="vertical 1-sigma, m")
    sigma_range_m: float | None = Field(description="1-sigma along the line of sight, m")
    sigma_speed_mps: float | None = Field(description="horizontal speed 1-sigma, m/s")


class Approach(_Model):
    cross_track_m: float | None = Field(description="right of the extended centreline, m")
    localizer_deviation_deg: float | None = Field(
        description="angle right of the centreline seen from the runway's far end, degrees"
    )
    glide_path_deviation_m: float | None = Field(description="height above the glide path, m")
    glide_path_deviation_deg: float | None = Field(
        description="elevation above the glide path from its ground intercept, degrees"
    )
    distance_to_threshold_m: float | None = Field(description="along-track, before it > 0, m")
    height_above_threshold_m: float | None = Field(description="height above threshold, m")
    groundspeed_mps: float | None = Field(description="horizontal speed, m/s")
    course_deg: float | None = Field(description="course over ground, true degrees")
    time_to_threshold_s: float | None = Field(description="at the current closing speed, s")


class Measurement(_Model):
    tips_uv: list[Vec2] = Field(description="two wing tips, distorted pixels")
    span_px: float = Field(description="wingspan in pixels")
    quality: float = Field(description="0..1")
    meas_range_m: float | None = Field(description="this frame's own range measurement, m")


class Track(_Model):
    """GET /api/track: the station's current answer to 'where is the aircraft now?'."""

    valid: bool = Field(description="True only when the position may be used for guidance")
    invalid_reason: str | None = Field(description="why not valid (None when valid)")
    status: str = Field(description="searching | tentative | confirmed | coasting | lost")
    seq: int | None = Field(description="frame sequence number")
    t_capture_s: float | None = Field(description="capture time, station monotonic clock, s")
    age_s: float | None = Field(description="seconds since capture at the time of the answer")
    range_m: float | None = Field(description="distance camera -> wing-tip midpoint, m")
    position_camera_m: Vec3 | None = Field(description="[x right, y down, z forward], m")
    velocity_camera_mps: Vec3 | None = Field(description="camera frame, m/s")
    position_runway_m: Vec3 | None = Field(description="[x along, y left, z up], m")
    velocity_runway_mps: Vec3 | None = Field(description="runway frame, m/s")
    position_geodetic: Geodetic | None
    velocity_ned_mps: Vec3 | None = Field(description="[north, east, down], m/s")
    accuracy: Accuracy | None
    protection_level_m: float | None = Field(description="integrity bound on the error, m")
    alert_limit_m: float = Field(description="protection level above this -> invalid, m")
    integrity_ok: bool = Field(description="protection level within the alert limit")
    approach: Approach | None
    measurement: Measurement | None
    gate_xyxy: list[int] | None = Field(description="search window [x0, y0, x1, y1], px")
    camera_stalled: bool = Field(description="no frame arrived within the read deadline")
    recording_session: int | None = Field(description="id of the session being recorded")
    vehicle_gps: Geodetic | None = Field(
        default=None, description="the aircraft's own GPS position (MAVLink downlink)"
    )
    vehicle_gps_difference_m: float | None = Field(
        default=None, description="3-D distance camera track <-> aircraft GPS, m"
    )


class HistoryPoint(_Model):
    seq: int
    t_capture_s: float
    valid: bool
    status: str
    range_m: float | None
    position_runway_m: Vec3 | None
    position_geodetic: Geodetic | None


class History(_Model):
    points: list[HistoryPoint]
    span_s: float = Field(description="seconds of history the station keeps")


class Health(_Model):
    status: str = Field(description="ok | degraded | down")
    camera: dict[str, Any] = Field(description="frames arriving: fps, lag, reconnects")
    pipeline: dict[str, Any] = Field(description="per-frame timings (ms, p50/p99/max)")
    link: dict[str, Any] | None = Field(description="MAVLink uplink/downlink state")
    recording_session: int | None
    worker_running: bool
    uptime_s: float
    last_error: str | None
    sun: dict[str, Any] | None = Field(
        default=None,
        description="the chain's sun (chain.sun): source simulator | clock | off | unknown, "
        "known, above_horizon, azimuth_deg, elevation_deg, updated_unix_s, note",
    )


class StationInfo(_Model):
    name: str
    camera: dict[str, Any] = Field(description="intrinsics: matrix, distortion, size, FOV")
    pose: dict[str, Any] = Field(description="camera geodetic position, orientation angles")
    runway: dict[str, Any] = Field(description="threshold, heading, glide path, size")
    geoid_separation_m: float
    source: str = Field(description="camera source kind: sim | file | folder | device | url")
    alert_limit_m: float
    wingspan_m: float


class Session(_Model):
    id: int
    name: str
    reason: str
    started_utc: str
    stopped_utc: str | None
    rows: int
    valid_rows: int
    frames: int


class Sessions(_Model):
    sessions: list[Session]
    recording_session: int | None


class ControlResult(_Model):
    ok: bool
    result: dict[str, Any]


class ErrorBody(_Model):
    detail: str
