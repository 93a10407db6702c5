from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from service.guidance.signing import (
    NEW_STREAM_WINDOW_TICKS,
    SigningRecord,
    parse_stream_name,
    start_timestamp,
    stream_name,
    ticks_from_unix,
    verify_frame,
)

KEY = bytes(range(32))
OTHER = bytes(range(1, 33))


def frame(key: bytes, ts: int, link_id: int = 0) -> bytearray:
    tx = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    tx.signing.secret_key, tx.signing.sign_outgoing = key, True
    tx.signing.timestamp, tx.signing.link_id = ts, link_id
    return bytearray(mav.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3).pack(tx))


def receiver(ts: int = 10**12) -> mav.MAVLinkSigning:
    s = mav.MAVLinkSigning()
    s.secret_key, s.timestamp = KEY, ts
    return s


def test_good_frame_accepted_and_advances_stream() -> None:
    s = receiver()
    assert verify_frame(s, frame(KEY, 10**12 + 5), 1, 1)
    assert s.stream_timestamps[(0, 1, 1)] == 10**12 + 5
    assert s.timestamp == 10**12 + 5


def test_replay_and_older_rejected() -> None:
    s = receiver()
    f = frame(KEY, 10**12 + 5)
    assert verify_frame(s, f, 1, 1)
    assert not verify_frame(s, f, 1, 1)
    assert not verify_frame(s, frame(KEY, 10**12 + 4), 1, 1)
    assert verify_frame(s, frame(KEY, 10**12 + 6), 1, 1)


def test_new_stream_older_than_a_minute_rejected() -> None:
    s = receiver()
    assert not verify_frame(s, frame(KEY, 10**12 - NEW_STREAM_WINDOW_TICKS - 1), 1, 1)
    assert verify_frame(s, frame(KEY, 10**12 - NEW_STREAM_WINDOW_TICKS + 1), 1, 1)


def test_wrong_key_does_not_poison_the_stream() -> None:
    """pymavlink 2.4.50 records the timestamp before checking the signature; we do not."""
    s = receiver()
    assert not verify_frame(s, frame(OTHER, 2**48 - 2), 1, 1)
    assert (0, 1, 1) not in s.stream_timestamps and s.timestamp == 10**12
    assert verify_frame(s, frame(KEY, 10**12 + 1), 1, 1)


@pytest.mark.parametrize("cut", [1, 6, 13, 20], ids=lambda c: f"cut{c}")
def test_truncated_rejected(cut: int) -> None:
    assert not verify_frame(receiver(), frame(KEY, 10**12 + 1)[:-cut], 1, 1)


def test_every_single_bit_flip_rejected() -> None:
    f = frame(KEY, 10**12 + 1)
    for i in range(len(f) * 8):
        g = bytearray(f)
        g[i // 8] ^= 1 << (i % 8)
        # the header fields are not this function's concern (the parser checks them) but a
        # flipped header byte changes the signed bytes, so the signature fails anyway
        assert not verify_frame(receiver(), g, 1, 1), i


def test_no_key_rejects() -> None:
    s = mav.MAVLinkSigning()
    assert not verify_frame(s, frame(KEY, 1), 1, 1)


def test_record_round_trip_and_errors() -> None:
    r = SigningRecord(tx_reserved=123, rx={"0/1/1": 5})
    assert SigningRecord.from_json(r.to_json()) == r
    for bad, msg in [
        ("nope", "not JSON"),
        ('{"version": 2, "tx_reserved": 1}', "version 1"),
        ('{"version": 1, "tx_reserved": -1}', "tx_reserved"),
        ('{"version": 1, "tx_reserved": 1, "rx": {"a": "b"}}', "rx"),
    ]:
        with pytest.raises(ValueError, match=msg):
            SigningRecord.from_json(bad)


def test_stream_names() -> None:
    assert parse_stream_name(stream_name((3, 1, 200))) == (3, 1, 200)
    assert parse_stream_name("x/1") is None


def test_start_timestamp_never_below_reservation_or_clock() -> None:
    now = 1_797_000_000.0
    assert start_timestamp(None, now) == ticks_from_unix(now)
    far = SigningRecord(tx_reserved=ticks_from_unix(now) + 10**7)
    assert start_timestamp(far, now) == far.tx_reserved + 1
    assert start_timestamp(far, now - 10**6) == far.tx_reserved + 1  # clock went backwards
    assert ticks_from_unix(float("nan")) == 0 and ticks_from_unix(0.0) == 0
