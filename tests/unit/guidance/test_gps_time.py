from __future__ import annotations

import calendar

import pytest

from service.guidance.gps_time import gps_minus_utc_s, gps_week_ms_to_utc, utc_to_gps_week_ms


def utc(*ymdhms: int) -> float:
    return float(calendar.timegm((*ymdhms,)))


@pytest.mark.parametrize(
    "when,week,week_ms",
    [
        # the second GPS week rollover: GPS week 2048 began 2019-04-06 23:59:42 UTC
        (utc(2019, 4, 7, 0, 0, 0), 2048, 18_000),
        (utc(2019, 4, 6, 23, 59, 42), 2048, 0),
        (utc(2019, 4, 6, 23, 59, 41), 2047, 604_799_000),
        # 2024-01-01 (Monday) 00:00 UTC: one day + 18 s into week 2295
        (utc(2024, 1, 1, 0, 0, 0), 2295, 86_418_000),
        (utc(1980, 1, 6, 0, 0, 0), 0, 0),
    ],
    ids=["rollover-2019", "week-start", "week-end", "2024", "epoch"],
)
def test_known_gps_times(when: float, week: int, week_ms: int) -> None:
    assert utc_to_gps_week_ms(when) == (week, week_ms)


def test_leap_second_boundary_2017() -> None:
    assert gps_minus_utc_s(utc(2016, 12, 31, 23, 59, 59)) == 17
    assert gps_minus_utc_s(utc(2017, 1, 1, 0, 0, 0)) == 18
    assert gps_minus_utc_s(utc(1980, 1, 6, 0, 0, 0)) == 0


def test_round_trip() -> None:
    for t in (utc(2026, 12, 13, 4, 0, 0) + 0.123, utc(2010, 5, 1, 12, 0, 0) + 0.5):
        w, ms = utc_to_gps_week_ms(t)
        assert gps_week_ms_to_utc(w, ms) == pytest.approx(t, abs=1e-3)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), 0.0, -1.0], ids=str)
def test_rejects_times_before_gps_epoch_or_non_finite(bad: float) -> None:
    with pytest.raises(ValueError, match="after 1980-01-06"):
        utc_to_gps_week_ms(bad)
