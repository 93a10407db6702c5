"""What the MAVLink adapter reports: link health, counters, latency and the vehicle's own state.

Plain frozen dataclasses of floats, ints, strings and dicts: `dataclasses.asdict(status)` is
JSON-serialisable as is. Times t_s are on the station clock (the pipeline's time base).
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True, slots=True)
class VehiclePosition:
    """A position the vehicle reported (its own GNSS or EKF): WGS84 degrees, metres MSL."""

    source: str  # "GLOBAL_POSITION_INT" | "GPS_RAW_INT" | "GPS2_RAW"
    lat_deg: float
    lon_deg: float
    alt_msl_m: float
    t_s: float
    fix_type: int | None = None
    satellites_visible: int | None = None
    eph_m: float | None = None  # GPS_RAW_INT h_acc (1-sigma) when reported
    relative_alt_m: float | None = None
    vel_ned_mps: tuple[float, float, float] | None = None


@dataclass(frozen=True, slots=True)
class VehicleAttitude:
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    t_s: float


@dataclass(frozen=True, slots=True)
class VehicleAltitude:
    """ALTITUDE message (or GLOBAL_POSITION_INT when ALTITUDE is not streamed)."""

    alt_msl_m: float
    alt_relative_m: float
    alt_terrain_m: float | None
    bottom_clearance_m: float | None
    t_s: float


@dataclass(frozen=True, slots=True)
class LatencyStats:
    """Capture-to-send latency of guidance messages over the last samples, milliseconds."""

    count: int = 0
    p50_ms: float | None = None
    p99_ms: float | None = None
    max_ms: float | None = None


@dataclass(frozen=True, slots=True)
class UplinkStatus:
    """Snapshot of the uplink (never contains the signing key).

    armed: operator intent; sending: the gate let guidance out on the last frame.
    gate_verdict: why the last frame's guidance was (not) sent.
    link_ok: a signed HEARTBEAT from the vehicle within link_timeout_s.
    sent / gate_rejected: per message kind / per verdict. incoming_accepted / incoming_rejected:
    per message type / per reason (bad_signature, bad_data, unsigned, foreign_system).
    rates_hz: measured send rate per kind over the last few seconds.
    vehicle_time_offset_s: vehicle UTC (SYSTEM_TIME) minus station UTC, when known.
    """

    armed: bool
    sending: bool
    gate_verdict: str
    link_ok: bool
    signing: bool
    vehicle_heartbeat_age_s: float | None
    unsigned_heartbeat_age_s: float | None
    vehicle_system_status: int | None
    link_losses: int
    sent: dict[str, int] = field(default_factory=dict)
    gate_rejected: dict[str, int] = field(default_factory=dict)
    incoming_accepted: dict[str, int] = field(default_factory=dict)
    incoming_rejected: dict[str, int] = field(default_factory=dict)
    rates_hz: dict[str, float] = field(default_factory=dict)
    latency: LatencyStats = field(default_factory=LatencyStats)
    vehicle_global_position: VehiclePosition | None = None
    vehicle_gps: VehiclePosition | None = None
    vehicle_gps2: VehiclePosition | None = None
    vehicle_attitude: VehicleAttitude | None = None
    vehicle_altitude: VehicleAltitude | None = None
    vehicle_time_offset_s: float | None = None
    timesync_replies: int = 0
    signing_persist_errors: int = 0  # failed writes of the signing timestamp file
    links: tuple[str, ...] = ()
