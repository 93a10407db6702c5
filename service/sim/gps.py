"""The aircraft's own GPS as a receiver logs it: single-point L1, its own rate and clock.

Error model (per ENU axis): a first-order Gauss-Markov process (correlation time
sc.gps_tau_s; slowly wandering satellite-geometry and atmosphere errors) plus 0.15 m white
noise. Horizontal RMS is sc.gps_sigma_m (about 1.5 m for a single-point L1 fix, as in paper
B's truth receiver); vertical per-axis sigma is 1.6 times the horizontal per-axis sigma.
The antenna is at the wing-tip midpoint, so GPS truth and the camera truth refer to one point.

Clock: receiver time t_rx = t_camera + sc.gps_clock_offset_s (the autopilot booted that long
before the video started; t_rx is also the tlog's time_boot_ms / 1000). Fixes are on the receiver's
own grid (1 / sc.gps_rate_hz, random phase), not on the camera's frame times.
"""

from __future__ import annotations

import csv
import math
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
from pymavlink.dialects.v20 import common as mavlink

from calibration.station import Station, enu_to_geodetic
from service.sim.scenario import Scenario, state_at
from service.sim.site import runway_axes_enu

FloatArray = npt.NDArray[np.float64]

GPS_CSV_COLUMNS = (
    "time_s",
    "lat_deg",
    "lon_deg",
    "height_m",
    "alt_msl_m",
    "vn_mps",
    "ve_mps",
    "vd_mps",
)
TLOG_EPOCH_US = 1_780_000_000_000_000  # wall-clock of the logging computer at t_rx = 0
GPS_MARGIN_S = 1.0
MAV_TYPE_FIXED_WING = 1
MAV_AUTOPILOT_GENERIC = 0


@dataclass(frozen=True, slots=True)
class GpsLog:
    """t_rx_s: (N,) receiver times. lla: (N, 3) lat_deg, lon_deg, ellipsoid height m.
    vel_ned_mps: (N, 3). err_enu_m: (N, 3) the error added (for tests and the note)."""

    t_rx_s: FloatArray
    lla: FloatArray
    vel_ned_mps: FloatArray
    err_enu_m: FloatArray
    geoid_separation_m: float


def simulate_gps(sc: Scenario, station: Station, duration_s: float) -> GpsLog:
    rng = np.random.default_rng([sc.seed, 303])
    dt = 1.0 / sc.gps_rate_hz
    phase = float(rng.uniform(0, dt))
    # the log starts before the first frame and ends after the last (GPS_MARGIN_S)
    t0 = max(0.0, sc.gps_clock_offset_s - GPS_MARGIN_S) + phase
    t_rx = np.arange(t0, sc.gps_clock_offset_s + duration_s + GPS_MARGIN_S, dt)
    t_cam = t_rx - sc.gps_clock_offset_s
    axes = runway_axes_enu(station.runway.heading_deg)
    states = [state_at(sc, float(t)) for t in t_cam]
    pos_enu = np.array([s.pos_rwy_m for s in states]) @ axes
    vel_enu = np.array([s.vel_rwy_mps for s in states]) @ axes
    sig_h = sc.gps_sigma_m / math.sqrt(2.0)
    sig = np.array([sig_h, sig_h, 1.6 * sig_h])
    phi = math.exp(-dt / sc.gps_tau_s)
    err = np.zeros((len(t_rx), 3))
    e = rng.standard_normal(3) * sig
    for k in range(len(t_rx)):
        err[k] = e
        e = phi * e + math.sqrt(1 - phi**2) * sig * rng.standard_normal(3)
    err += 0.15 * rng.standard_normal(err.shape)
    lla = enu_to_geodetic(station.runway.threshold, pos_enu + err)
    vel_ned = np.column_stack([vel_enu[:, 1], vel_enu[:, 0], -vel_enu[:, 2]])
    vel_ned += 0.1 * rng.standard_normal(vel_ned.shape)
    return GpsLog(t_rx, lla, vel_ned, err, station.geoid_separation_m)


def write_gps_csv(path: Path, log: GpsLog) -> None:
    with path.open("w", newline="", encoding="utf-8") as fh:
        wr = csv.writer(fh)
        wr.writerow(GPS_CSV_COLUMNS)
        for t, (lat, lon, hgt), (vn, ve, vd) in zip(
            log.t_rx_s, log.lla, log.vel_ned_mps, strict=True
        ):
            wr.writerow(
                [
                    f"{t:.3f}",
                    f"{lat:.8f}",
                    f"{lon:.8f}",
                    f"{hgt:.3f}",
                    f"{hgt - log.geoid_separation_m:.3f}",
                    f"{vn:.2f}",
                    f"{ve:.2f}",
                    f"{vd:.2f}",
                ]
            )


def write_tlog(path: Path, log: GpsLog, ground_height_m: float) -> None:
    """MAVLink 2 telemetry log: each message prefixed by its big-endian uint64 wall-clock
    time in microseconds (the .tlog format). GLOBAL_POSITION_INT at the receiver rate
    (time_boot_ms = receiver time, alt = MSL mm, relative_alt above the threshold), plus a
    HEARTBEAT every second."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    next_hb = -1.0
    with path.open("wb") as fh:
        for t, (lat, lon, hgt), (vn, ve, vd) in zip(
            log.t_rx_s, log.lla, log.vel_ned_mps, strict=True
        ):
            stamp = struct.pack(">Q", TLOG_EPOCH_US + round(t * 1e6))
            if t >= next_hb:
                hb = mavlink.MAVLink_heartbeat_message(
                    MAV_TYPE_FIXED_WING, MAV_AUTOPILOT_GENERIC, 0, 0, 4, 3
                )
                fh.write(stamp + hb.pack(mav))
                next_hb = t + 1.0
            hdg = (math.degrees(math.atan2(ve, vn)) % 360.0) * 100.0
            msg = mavlink.MAVLink_global_position_int_message(
                round(t * 1000.0),
                round(lat * 1e7),
                round(lon * 1e7),
                round((hgt - log.geoid_separation_m) * 1000.0),
                round((hgt - ground_height_m) * 1000.0),
                round(vn * 100.0),
                round(ve * 100.0),
                round(vd * 100.0),
                round(hdg) % 36000,
            )
            fh.write(stamp + msg.pack(mav))
