from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from service.guidance.downlink import VehicleState, apply_message


def test_heartbeat_only_from_an_autopilot() -> None:
    s = apply_message(VehicleState(), mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3), 1.0, 0.0)
    assert s.heartbeat_t_s is None  # a GCS (autopilot INVALID)
    s = apply_message(s, mav.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3), 2.0, 0.0)
    assert s.heartbeat_t_s == 2.0 and s.system_status == 4


def test_global_position_int_units_and_fallback_altitude() -> None:
    m = mav.MAVLink_global_position_int_message(
        1, 473_977_000, 85_456_000, 512_340, 62_100, 1200, -50, 310, 9000
    )
    s = apply_message(VehicleState(), m, 3.0, 0.0)
    p = s.global_position
    assert p is not None and p.source == "GLOBAL_POSITION_INT"
    assert (p.lat_deg, p.lon_deg, p.alt_msl_m) == pytest.approx((47.3977, 8.5456, 512.34))
    assert p.relative_alt_m == pytest.approx(62.1)
    assert p.vel_ned_mps == pytest.approx((12.0, -0.5, 3.1))
    assert s.altitude is not None and s.altitude.alt_msl_m == pytest.approx(512.34)


def test_gps_raw_and_gps2() -> None:
    raw = mav.MAVLink_gps_raw_int_message(
        1, 3, 473_977_000, 85_456_000, 512_340, 90, 120, 2500, 9000, 14, 0, 1800, 0, 0, 0, 0
    )
    s = apply_message(VehicleState(), raw, 1.0, 0.0)
    assert s.gps is not None and s.gps.fix_type == 3 and s.gps.satellites_visible == 14
    assert s.gps.eph_m == pytest.approx(1.8)
    g2 = mav.MAVLink_gps2_raw_message(
        1, 3, 473_977_100, 85_456_000, 512_000, 90, 120, 2500, 9000, 9, 0, 0
    )
    s = apply_message(s, g2, 1.5, 0.0)
    assert s.gps2 is not None and s.gps2.source == "GPS2_RAW" and s.gps2.eph_m is None


def test_attitude_altitude_local_system_time() -> None:
    s = apply_message(
        VehicleState(), mav.MAVLink_attitude_message(1, 0.1, -0.05, 1.5, 0, 0, 0), 1.0, 0.0
    )
    assert s.attitude is not None and s.attitude.yaw_rad == pytest.approx(1.5)
    alt = mav.MAVLink_altitude_message(1, 500.0, 510.0, 510.2, 60.0, float("nan"), -1.0)
    s = apply_message(s, alt, 1.1, 0.0)
    assert s.altitude is not None and s.altitude.alt_msl_m == pytest.approx(510.0)
    assert s.altitude.alt_terrain_m is None and s.altitude.bottom_clearance_m is None
    s = apply_message(
        s, mav.MAVLink_local_position_ned_message(1, 10.0, -20.0, -30.0, 0, 0, 0), 1.2, 0.0
    )
    assert s.local_ned is not None and list(s.local_ned.pos_ned_m) == [10.0, -20.0, -30.0]
    s = apply_message(
        s, mav.MAVLink_system_time_message(1_800_000_000_500_000, 5), 1.3, 1_800_000_000.0
    )
    assert s.time_offset_s is not None and math.isclose(s.time_offset_s, 0.5, abs_tol=1e-6)
    # a vehicle without a clock (time_unix_usec 0) leaves the offset unknown
    assert (
        apply_message(VehicleState(), mav.MAVLink_system_time_message(0, 5), 1.0, 1e9).time_offset_s
        is None
    )


def test_unknown_message_leaves_state() -> None:
    s = VehicleState(heartbeat_t_s=1.0)
    assert apply_message(s, mav.MAVLink_vfr_hud_message(1, 2, 3, 4, 5, 6), 2.0, 0.0) is s
