"""UTC <-> GPS time (week number and milliseconds of week), with the leap-second table.

GPS time started 1980-01-06T00:00:00 UTC and does not insert leap seconds, so
GPS = UTC + (number of leap seconds inserted since 1980). The table ends with the leap second
of 2016-12-31; IERS has announced none since (Bulletin C). A new one must be added here.
"""

from __future__ import annotations

import calendar
import math

GPS_EPOCH_UNIX_S = calendar.timegm((1980, 1, 6, 0, 0, 0))
SECONDS_PER_WEEK = 7 * 86400

# (UTC date the new offset takes effect, GPS - UTC in seconds from then on)
_LEAP_TABLE: tuple[tuple[tuple[int, int, int], int], ...] = (
    ((1981, 7, 1), 1),
    ((1982, 7, 1), 2),
    ((1983, 7, 1), 3),
    ((1985, 7, 1), 4),
    ((1988, 1, 1), 5),
    ((1990, 1, 1), 6),
    ((1991, 1, 1), 7),
    ((1992, 7, 1), 8),
    ((1993, 7, 1), 9),
    ((1994, 7, 1), 10),
    ((1996, 1, 1), 11),
    ((1997, 7, 1), 12),
    ((1999, 1, 1), 13),
    ((2006, 1, 1), 14),
    ((2009, 1, 1), 15),
    ((2012, 7, 1), 16),
    ((2015, 7, 1), 17),
    ((2017, 1, 1), 18),
)
_LEAPS_UNIX: tuple[tuple[int, int], ...] = tuple(
    (calendar.timegm((y, m, d, 0, 0, 0)), n) for (y, m, d), n in _LEAP_TABLE
)


def gps_minus_utc_s(utc_unix_s: float) -> int:
    """Leap seconds GPS is ahead of UTC at the given UTC instant."""
    n = 0
    for t, leaps in _LEAPS_UNIX:
        if utc_unix_s >= t:
            n = leaps
    return n


def utc_to_gps_week_ms(utc_unix_s: float) -> tuple[int, int]:
    """UTC (Unix seconds) -> (GPS week, milliseconds of week), truncated to the millisecond."""
    if not math.isfinite(utc_unix_s) or utc_unix_s < GPS_EPOCH_UNIX_S:
        raise ValueError(f"UTC time must be finite and after 1980-01-06, got {utc_unix_s}")
    gps_s = utc_unix_s - GPS_EPOCH_UNIX_S + gps_minus_utc_s(utc_unix_s)
    total_ms = math.floor(gps_s * 1000.0)
    week, ms = divmod(total_ms, SECONDS_PER_WEEK * 1000)
    return week, ms


def gps_week_ms_to_utc(week: int, week_ms: int) -> float:
    """Inverse of utc_to_gps_week_ms (UTC Unix seconds)."""
    gps_s = week * SECONDS_PER_WEEK + week_ms / 1000.0
    approx = GPS_EPOCH_UNIX_S + gps_s
    return approx - gps_minus_utc_s(approx - gps_minus_utc_s(approx))
