"""Eqs. (1)-(2) of paper C: the DME slant range from an interrogation round trip.

The interrogator sends a pulse pair at t_i; the ground transponder replies after a fixed
delay t_h (50 us on X channels, 36 us on Y channels); the reply arrives at t_r. The range is
half the round-trip path with the delay removed.
"""

from __future__ import annotations

import math
from enum import StrEnum

import numpy as np
import numpy.typing as npt

from service.errors import InputError

FloatArray = npt.NDArray[np.float64]

SPEED_OF_LIGHT_M_S = 299_792_458.0


class DmeChannel(StrEnum):
    X = "X"
    Y = "Y"


# Transponder reply delay t_h per channel, seconds (section 2-1 of paper C).
TRANSPONDER_DELAY_S: dict[DmeChannel, float] = {DmeChannel.X: 50e-6, DmeChannel.Y: 36e-6}


def slant_range_m(
    t_interrogate_s: float, t_reply_s: float, channel: DmeChannel = DmeChannel.X
) -> float:
    """Eq. (2): rho = c (t_r - t_i - t_h) / 2, metres.

    Raises InputError when the reply came back sooner than the transponder delay allows.
    """
    delay_s = TRANSPONDER_DELAY_S[channel]
    flight_s = t_reply_s - t_interrogate_s - delay_s
    if not math.isfinite(flight_s) or flight_s < 0.0:
        raise InputError(
            f"reply must arrive at least t_h = {delay_s * 1e6:.0f} us after interrogation "
            f"(channel {channel.value}), "
            f"got t_r - t_i = {(t_reply_s - t_interrogate_s) * 1e6:.3f} us"
        )
    return SPEED_OF_LIGHT_M_S * flight_s / 2.0


def reply_time_s(
    t_interrogate_s: float, range_m: float, channel: DmeChannel = DmeChannel.X
) -> float:
    """Inverse of eq. (2): the reply instant for a given slant range (for simulation)."""
    if not math.isfinite(range_m) or range_m < 0.0:
        raise InputError(f"range must be a finite non-negative number of metres, got {range_m}")
    return t_interrogate_s + TRANSPONDER_DELAY_S[channel] + 2.0 * range_m / SPEED_OF_LIGHT_M_S


def round_trip_motion_m(
    speed_m_s: float,
    range_m: float,
    channel: DmeChannel = DmeChannel.X,
    speed_of_light_m_s: float = SPEED_OF_LIGHT_M_S,
) -> float:
    """Eq. (1): distance the aircraft flies during one round trip, metres.

    The paper uses c = 3e8 m/s, 195 m/s and 200 nm (3.7e5 m) and finds 0.49 m, which is why
    the range is treated as taken at one instant.
    """
    return speed_m_s * (2.0 * range_m / speed_of_light_m_s + TRANSPONDER_DELAY_S[channel])


def geometric_range_m(station_m: FloatArray, aircraft_m: FloatArray) -> FloatArray:
    """Euclidean range between (..., 3) station and (..., 3) aircraft positions (same frame)."""
    return np.asarray(np.linalg.norm(np.asarray(station_m) - np.asarray(aircraft_m), axis=-1))
