from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from service.guidance import encode
from service.guidance.compute import guidance_from_track
from service.guidance.gps_time import utc_to_gps_week_ms

from ._scene import make_station, on_glide_path, track_at

STATION = make_station()
UTC = 1_797_000_000.25  # 2026-12-12
G = guidance_from_track(
    track_at(STATION, on_glide_path(STATION, 1000.0), np.array([60.0, 0.0, -3.0]), 7.0), STATION
)
assert G is not None


def round_trip(msg: object) -> object:
    """Pack with a signing MAVLink 2 encoder, decode with a fresh parser with the same key."""
    key = bytes(range(32))
    tx = mav.MAVLink(None, srcSystem=250, srcComponent=220)
    tx.signing.secret_key, tx.signing.sign_outgoing, tx.signing.timestamp = key, True, 10**12
    buf = msg.pack(tx)  # type: ignore[attr-defined]
    rx = mav.MAVLink(None)
    rx.signing.secret_key = key
    out = rx.parse_char(bytearray(buf))
    assert out is not None and out.get_signed()
    return out


def test_gps_input_fields() -> None:
    assert G is not None
    m = round_trip(encode.encode_gps_input(G, UTC, gps_id=0))
    week, week_ms = utc_to_gps_week_ms(UTC)
    assert (m.time_week, m.time_week_ms) == (week, week_ms)  # type: ignore[attr-defined]
    assert m.time_usec == round(UTC * 1e6)  # type: ignore[attr-defined]
    assert m.fix_type == mav.GPS_FIX_TYPE_3D_FIX  # type: ignore[attr-defined]
    assert m.lat == round(G.lat_deg * 1e7) and m.lon == round(G.lon_deg * 1e7)  # type: ignore[attr-defined]
    assert m.alt == pytest.approx(G.alt_msl_m, abs=1e-3)  # type: ignore[attr-defined]
    assert (m.vn, m.ve, m.vd) == pytest.approx(tuple(G.vel_ned_mps), abs=1e-4)  # type: ignore[attr-defined]
    assert m.horiz_accuracy == pytest.approx(G.sigma_h_m, rel=1e-6)  # type: ignore[attr-defined]
    assert m.vert_accuracy == pytest.approx(G.sigma_v_m, rel=1e-6)  # type: ignore[attr-defined]
    assert m.hdop == pytest.approx(G.sigma_h_m, rel=1e-6)  # type: ignore[attr-defined]
    assert m.ignore_flags == mav.GPS_INPUT_IGNORE_FLAG_SPEED_ACCURACY  # type: ignore[attr-defined]
    assert m.satellites_visible == 0  # type: ignore[attr-defined]


def test_gps_input_speed_accuracy_and_invalid_fix() -> None:
    assert G is not None
    m = encode.encode_gps_input(replace(G, sigma_speed_mps=0.7, valid=False), UTC, gps_id=1)
    assert m.ignore_flags == 0 and m.speed_accuracy == pytest.approx(0.7)
    assert m.fix_type == mav.GPS_FIX_TYPE_NO_FIX and m.gps_id == 1


def test_global_position_sensor() -> None:
    assert G is not None
    m = round_trip(
        encode.encode_global_position_sensor(
            G,
            utc_capture_s=UTC,
            utc_send_s=UTC + 0.042,
            target_system=1,
            target_component=0,
            sensor_id=3,
        )
    )
    assert m.get_msgId() == 296  # type: ignore[attr-defined]
    assert m.processing_time == 42_000 and m.id == 3  # type: ignore[attr-defined]
    assert m.time_usec == round((UTC + 0.042) * 1e6)  # type: ignore[attr-defined]
    assert m.alt_ellipsoid == pytest.approx(G.alt_ellipsoid_m, abs=1e-3)  # type: ignore[attr-defined]
    assert m.alt == pytest.approx(G.alt_msl_m, abs=1e-3)  # type: ignore[attr-defined]
    assert m.eph == pytest.approx(G.sigma_h_m, rel=1e-6)  # type: ignore[attr-defined]
    assert m.source == mav.GLOBAL_POSITION_SRC_VISION and m.flags == 0  # type: ignore[attr-defined]


def test_odometry_threshold_frame() -> None:
    assert G is not None
    pos = np.array([-10.0, -1000.0, -67.0])
    m = round_trip(encode.encode_odometry(G, pos, UTC, reset_counter=258))
    assert (m.x, m.y, m.z) == pytest.approx(tuple(pos))  # type: ignore[attr-defined]
    assert m.frame_id == mav.MAV_FRAME_LOCAL_NED  # type: ignore[attr-defined]
    assert math.isnan(m.q[0]) and m.reset_counter == 2  # type: ignore[attr-defined]
    cov = m.pose_covariance  # type: ignore[attr-defined]
    assert cov[0] == pytest.approx(G.cov_ned_m2[0, 0], rel=1e-6)
    assert cov[6] == pytest.approx(G.cov_ned_m2[1, 1], rel=1e-6)
    assert cov[11] == pytest.approx(G.cov_ned_m2[2, 2], rel=1e-6)
    assert math.isnan(cov[15])
    assert math.isnan(m.velocity_covariance[0])  # type: ignore[attr-defined]


def test_odometry_velocity_covariance_is_the_tracks() -> None:
    """vz's variance is the track's vertical velocity variance ((m/s)^2), not the vertical
    position variance (m^2) it once was."""
    out = track_at(STATION, on_glide_path(STATION, 1000.0), np.array([60.0, 0.0, -3.0]), 7.0)
    cv_cam = np.diag([0.04, 0.09, 0.64])
    g = guidance_from_track(replace(out, cov_vel_cam_m2ps2=cv_cam), STATION)
    assert g is not None and g.cov_vel_ned_m2ps2 is not None
    m = round_trip(encode.encode_odometry(g, np.zeros(3), UTC, reset_counter=0))
    vc = m.velocity_covariance  # type: ignore[attr-defined]
    c = g.cov_vel_ned_m2ps2
    assert (vc[0], vc[1], vc[2], vc[6], vc[7], vc[11]) == pytest.approx(
        (c[0, 0], c[0, 1], c[0, 2], c[1, 1], c[1, 2], c[2, 2]), rel=1e-6, abs=1e-9
    )
    assert float(np.trace(c)) == pytest.approx(float(np.trace(cv_cam)), rel=1e-9)
    assert vc[11] != pytest.approx(g.sigma_v_m**2, rel=1e-3)
    assert math.isnan(vc[15])  # angular rates unknown


def test_landing_target_offset_and_local_frames() -> None:
    assert G is not None
    off = np.array([5.0, 1000.0, 60.0])
    m = encode.encode_landing_target(G, off, UTC, None)
    assert m.frame == mav.MAV_FRAME_LOCAL_OFFSET_NED and (m.x, m.y, m.z) == pytest.approx(off)
    assert m.distance == pytest.approx(float(np.linalg.norm(off)))
    assert m.position_valid == 1
    local = encode.VehicleLocal(pos_ned_m=np.array([100.0, -900.0, -70.0]), t_s=1.0)
    m2 = round_trip(encode.encode_landing_target(G, off, UTC, local))
    assert m2.frame == mav.MAV_FRAME_LOCAL_NED  # type: ignore[attr-defined]
    assert (m2.x, m2.y, m2.z) == pytest.approx((105.0, 100.0, -10.0))  # type: ignore[attr-defined]


def test_deviations_named_values() -> None:
    assert G is not None
    msgs = [round_trip(m) for m in encode.encode_deviations(G, 1234)]
    names = [m.name for m in msgs]  # type: ignore[attr-defined]
    assert names == list(encode.DEVIATION_NAMES)
    values = dict(zip(names, (m.value for m in msgs), strict=True))  # type: ignore[attr-defined]
    assert values["DTHR_M"] == pytest.approx(1000.0, abs=1e-3)
    assert values["XTRK_M"] == pytest.approx(0.0, abs=1e-3)


def test_heartbeat_and_time_messages() -> None:
    hb = round_trip(encode.encode_heartbeat(mav.MAV_STATE_ACTIVE))
    assert hb.type == mav.MAV_TYPE_GPS and hb.autopilot == mav.MAV_AUTOPILOT_INVALID  # type: ignore[attr-defined]
    ts = round_trip(encode.encode_timesync_reply(123, 456))
    assert (ts.tc1, ts.ts1) == (123, 456)  # type: ignore[attr-defined]
    st = round_trip(encode.encode_system_time(UTC, 99))
    assert st.time_unix_usec == round(UTC * 1e6)  # type: ignore[attr-defined]
