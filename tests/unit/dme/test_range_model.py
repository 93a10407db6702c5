"""Eqs. (1)-(2): DME slant range from a round trip with transponder delay."""

import pytest

from service.dme.range_model import (
    TRANSPONDER_DELAY_S,
    DmeChannel,
    reply_time_s,
    round_trip_motion_m,
    slant_range_m,
)
from service.errors import InputError


@pytest.mark.parametrize("channel", [DmeChannel.X, DmeChannel.Y], ids=["X", "Y"])
def test_round_trip_recovers_range(channel: DmeChannel) -> None:
    t_r = reply_time_s(12.5, 123_456.789, channel)
    assert slant_range_m(12.5, t_r, channel) == pytest.approx(123_456.789, abs=1e-4)


def test_transponder_delays_are_the_papers() -> None:
    assert TRANSPONDER_DELAY_S[DmeChannel.X] == 50e-6
    assert TRANSPONDER_DELAY_S[DmeChannel.Y] == 36e-6


def test_delay_is_removed_not_ranged() -> None:
    # A reply exactly t_h after interrogation is a zero range.
    assert slant_range_m(1.0, 1.0 + 50e-6, DmeChannel.X) == pytest.approx(0.0, abs=1e-6)
    # Same reply timing read as a Y channel: 14 us more flight -> ~2.1 km.
    assert slant_range_m(1.0, 1.0 + 50e-6, DmeChannel.Y) == pytest.approx(2098.5, abs=0.5)


def test_eq1_motion_during_round_trip_is_049_m() -> None:
    assert round_trip_motion_m(195.0, 3.7e5, speed_of_light_m_s=3e8) == pytest.approx(
        0.49, abs=0.005
    )


def test_reply_before_delay_is_rejected() -> None:
    with pytest.raises(InputError, match="at least t_h = 50 us"):
        slant_range_m(1.0, 1.0 + 10e-6)


def test_negative_range_is_rejected() -> None:
    with pytest.raises(InputError, match="non-negative"):
        reply_time_s(0.0, -5.0)
