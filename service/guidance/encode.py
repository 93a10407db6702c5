"""Pure MAVLink encoders, one per uplink profile: Guidance -> pymavlink message objects.

No socket, no clock: every time is a parameter. The link adapter packs (signs) and sends.
Message classes come from pymavlink's MAVLink 2 ardupilotmega dialect (a superset of common,
including GLOBAL_POSITION_SENSOR, id 296, in pymavlink 2.4.50).

Times passed in:
- utc_capture_s: UTC (Unix seconds) of the camera exposure the guidance was computed from.
- utc_send_s: UTC at transmission.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from pymavlink.dialects.v20 import ardupilotmega as mav

from service.guidance.compute import Guidance
from service.guidance.gps_time import utc_to_gps_week_ms

FloatArray = npt.NDArray[np.float64]

# GPS_INPUT: ArduPilot (GPS1_TYPE=14) reads every field not flagged; the speed accuracy is only
# known when the tracker supplies a velocity covariance.
GPS_INPUT_ALL_FIELDS = 0
GPS_INPUT_NO_SPEED_ACCURACY = mav.GPS_INPUT_IGNORE_FLAG_SPEED_ACCURACY
# A camera sees no satellites; the autopilot must not take this for a GNSS receiver's count.
SATELLITES_VISIBLE = 0
# DOP = sigma / UERE. With a 1 m reference range error the DOP equals the 1-sigma error in
# metres, which keeps it meaningful to GPS_HDOP_GOOD-style checks.
REFERENCE_UERE_M = 1.0
# GPS_INPUT.yaw: 0 = not available.
YAW_NOT_AVAILABLE = 0
# NAMED_VALUE_FLOAT names (<= 10 characters each).
DEVIATION_NAMES: tuple[str, ...] = ("XTRK_M", "GPDEV_M", "GPDEV_DEG", "DTHR_M", "HTHR_M")
NAN_COV21 = [math.nan] + [0.0] * 20


def _deg_e7(deg: float) -> int:
    return round(deg * 1e7)


def _usec(t_s: float) -> int:
    return max(0, round(t_s * 1e6))


def encode_gps_input(
    g: Guidance, utc_capture_s: float, gps_id: int
) -> mav.MAVLink_gps_input_message:
    """GPS_INPUT (232) for ArduPilot's MAVLink GPS driver.

    time_usec: capture time (UTC us); time_week/time_week_ms: GPS time of the capture (so the
    autopilot's GPS_DELAY_MS compensates only the transport). fix_type 3 only when valid.
    horiz/vert accuracy: 1-sigma from the covariance; hdop/vdop = sigma / REFERENCE_UERE_M.
    """
    week, week_ms = utc_to_gps_week_ms(utc_capture_s)
    flags = GPS_INPUT_ALL_FIELDS if g.sigma_speed_mps is not None else GPS_INPUT_NO_SPEED_ACCURACY
    vn, ve, vd = (float(v) for v in g.vel_ned_mps)
    return mav.MAVLink_gps_input_message(
        time_usec=_usec(utc_capture_s),
        gps_id=gps_id,
        ignore_flags=flags,
        time_week_ms=week_ms,
        time_week=week,
        fix_type=mav.GPS_FIX_TYPE_3D_FIX if g.valid else mav.GPS_FIX_TYPE_NO_FIX,
        lat=_deg_e7(g.lat_deg),
        lon=_deg_e7(g.lon_deg),
        alt=float(g.alt_msl_m),
        hdop=float(g.sigma_h_m / REFERENCE_UERE_M),
        vdop=float(g.sigma_v_m / REFERENCE_UERE_M),
        vn=vn,
        ve=ve,
        vd=vd,
        speed_accuracy=float(g.sigma_speed_mps) if g.sigma_speed_mps is not None else 0.0,
        horiz_accuracy=float(g.sigma_h_m),
        vert_accuracy=float(g.sigma_v_m),
        satellites_visible=SATELLITES_VISIBLE,
        yaw=YAW_NOT_AVAILABLE,
    )


def encode_global_position_sensor(
    g: Guidance,
    *,
    utc_capture_s: float,
    utc_send_s: float,
    target_system: int,
    target_component: int,
    sensor_id: int,
) -> mav.MAVLink_global_position_sensor_message:
    """GLOBAL_POSITION_SENSOR (296), PX4's auxiliary global position.

    time_usec: transmission time (UTC us); processing_time: exposure -> transmission (us).
    eph/epv: 1-sigma horizontal (DRMS) and vertical error from the covariance.
    """
    processing_us = max(0, min(2**32 - 1, round((utc_send_s - utc_capture_s) * 1e6)))
    return mav.MAVLink_global_position_sensor_message(
        target_system=target_system,
        target_component=target_component,
        id=sensor_id,
        time_usec=_usec(utc_send_s),
        processing_time=processing_us,
        source=mav.GLOBAL_POSITION_SRC_VISION,
        flags=0 if g.valid else mav.GLOBAL_POSITION_UNHEALTHY,
        lat=_deg_e7(g.lat_deg),
        lon=_deg_e7(g.lon_deg),
        alt_ellipsoid=float(g.alt_ellipsoid_m),
        alt=float(g.alt_msl_m),
        eph=float(g.sigma_h_m),
        epv=float(g.sigma_v_m),
    )


def _cov21(c3: FloatArray) -> list[float]:
    """Upper-right triangle of a 6x6 covariance, row-major, from a 3x3 translational block.

    The rotational block is unknown (the camera does not measure attitude): NaN variances.
    """
    full = np.zeros((6, 6))
    full[:3, :3] = c3
    full[3, 3] = full[4, 4] = full[5, 5] = math.nan
    return [float(full[i, j]) for i in range(6) for j in range(i, 6)]


def encode_odometry(
    g: Guidance, pos_thr_ned_m: FloatArray, utc_capture_s: float, reset_counter: int
) -> mav.MAVLink_odometry_message:
    """ODOMETRY (331): position in a local NED frame whose origin is the runway threshold.

    pos_thr_ned_m: (3,) aircraft position in that frame. Velocity in the same NED frame
    (child_frame_id = MAV_FRAME_LOCAL_NED). Attitude unknown: q = [NaN, 0, 0, 0].
    pose_covariance / velocity_covariance: the track's NED position (m^2) and velocity
    ((m/s)^2) covariances, rotational entries NaN.
    time_usec: capture time (UTC us).
    """
    # The track's own NED velocity covariance; unknown (NaN first element) without one.
    vel_cov = NAN_COV21 if g.cov_vel_ned_m2ps2 is None else _cov21(g.cov_vel_ned_m2ps2)
    x, y, z = (float(c) for c in pos_thr_ned_m)
    vx, vy, vz = (float(v) for v in g.vel_ned_mps)
    return mav.MAVLink_odometry_message(
        time_usec=_usec(utc_capture_s),
        frame_id=mav.MAV_FRAME_LOCAL_NED,
        child_frame_id=mav.MAV_FRAME_LOCAL_NED,
        x=x,
        y=y,
        z=z,
        q=[math.nan, 0.0, 0.0, 0.0],
        vx=vx,
        vy=vy,
        vz=vz,
        rollspeed=math.nan,
        pitchspeed=math.nan,
        yawspeed=math.nan,
        pose_covariance=_cov21(g.cov_ned_m2),
        velocity_covariance=vel_cov,
        reset_counter=reset_counter & 0xFF,
        estimator_type=mav.MAV_ESTIMATOR_TYPE_VISION,
        quality=0,
    )


@dataclass(frozen=True, slots=True)
class VehicleLocal:
    """The vehicle's own LOCAL_POSITION_NED (m), to place the target in its EKF frame."""

    pos_ned_m: FloatArray  # (3,)
    t_s: float


def encode_landing_target(
    g: Guidance,
    touchdown_offset_ned_m: FloatArray,
    utc_capture_s: float,
    vehicle_local: VehicleLocal | None,
) -> mav.MAVLink_landing_target_message:
    """LANDING_TARGET (149): the touchdown point relative to the vehicle.

    touchdown_offset_ned_m: (3,) vector aircraft -> touchdown point, NED at the aircraft.
    With a fresh vehicle LOCAL_POSITION_NED the target is given in the vehicle's
    MAV_FRAME_LOCAL_NED (what PX4's landing-target estimator reads: vehicle position plus the
    measured offset); otherwise in MAV_FRAME_LOCAL_OFFSET_NED (the offset itself).
    angle_x/angle_y: offset angles about the local vertical (north and east components),
    distance: slant range to the target.
    """
    off = np.asarray(touchdown_offset_ned_m, dtype=np.float64)
    if vehicle_local is not None:
        frame = mav.MAV_FRAME_LOCAL_NED
        pos = vehicle_local.pos_ned_m + off
    else:
        frame = mav.MAV_FRAME_LOCAL_OFFSET_NED
        pos = off
    dn, de, dd = (float(c) for c in off)
    down = max(dd, 1e-3)
    return mav.MAVLink_landing_target_message(
        time_usec=_usec(utc_capture_s),
        target_num=0,
        frame=frame,
        angle_x=math.atan2(dn, down),
        angle_y=math.atan2(de, down),
        distance=float(np.linalg.norm(off)),
        size_x=0.0,
        size_y=0.0,
        x=float(pos[0]),
        y=float(pos[1]),
        z=float(pos[2]),
        q=[1.0, 0.0, 0.0, 0.0],
        type=mav.LANDING_TARGET_TYPE_VISION_OTHER,
        position_valid=1 if g.valid else 0,
    )


def encode_deviations(
    g: Guidance, time_boot_ms: int
) -> list[mav.MAVLink_named_value_float_message]:
    """NAMED_VALUE_FLOAT, one per entry of DEVIATION_NAMES (cross-track m, glide-path m and
    deg, distance to threshold m, height above threshold m), for displays."""
    values = (
        g.cross_track_m,
        g.glide_path_deviation_m,
        g.glide_path_deviation_deg,
        g.distance_to_threshold_m,
        g.height_above_threshold_m,
    )
    tb = time_boot_ms & 0xFFFFFFFF
    return [
        mav.MAVLink_named_value_float_message(
            time_boot_ms=tb, name=name.encode("ascii"), value=float(v)
        )
        for name, v in zip(DEVIATION_NAMES, values, strict=True)
    ]


def encode_heartbeat(system_status: int) -> mav.MAVLink_heartbeat_message:
    """HEARTBEAT of the station: a GPS-type component with no autopilot."""
    return mav.MAVLink_heartbeat_message(
        type=mav.MAV_TYPE_GPS,
        autopilot=mav.MAV_AUTOPILOT_INVALID,
        base_mode=0,
        custom_mode=0,
        system_status=system_status,
        mavlink_version=3,
    )


def encode_timesync_reply(tc1_ns: int, ts1: int) -> mav.MAVLink_timesync_message:
    """TIMESYNC response: tc1 = our time (ns) at receipt, ts1 echoed from the request."""
    return mav.MAVLink_timesync_message(tc1=tc1_ns, ts1=ts1)


def encode_system_time(utc_s: float, time_boot_ms: int) -> mav.MAVLink_system_time_message:
    return mav.MAVLink_system_time_message(
        time_unix_usec=_usec(utc_s), time_boot_ms=time_boot_ms & 0xFFFFFFFF
    )
