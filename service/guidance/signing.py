"""MAVLink 2 signing: the signature check and the timestamp bookkeeping (pure, no I/O).

Why not pymavlink's own check: in pymavlink 2.4.50, MAVLink.check_signature records a frame's
timestamp for its (link id, system, component) stream BEFORE verifying the signature. One
forged frame with a wrong key and a timestamp near 2^48 therefore makes every later genuine
frame of that stream look "old", which silences the vehicle. verify_frame checks the
signature first and only then advances the stream's timestamp; replay rules are otherwise
the ones of the MAVLink signing spec (strictly increasing per stream, a new stream at most
one minute behind our own timestamp).

Timestamps are in units of 10 us since 2015-01-01T00:00:00Z (MAVLink signing spec).
"""

from __future__ import annotations

import hashlib
import hmac
import json
import math
import struct
from dataclasses import dataclass, field
from typing import Any

SIGNING_EPOCH_UNIX_S = 1420070400
TICKS_PER_S = 100_000
NEW_STREAM_WINDOW_TICKS = 60 * TICKS_PER_S  # one minute
SIGNATURE_BLOCK_LEN = 13  # link id (1) + timestamp (6) + signature (6)
MAX_TIMESTAMP = 2**48 - 1


def ticks_from_unix(t_unix_s: float) -> int:
    """Signing timestamp for a Unix time (never below the signing epoch)."""
    if not math.isfinite(t_unix_s):
        return 0
    return max(0, int((t_unix_s - SIGNING_EPOCH_UNIX_S) * TICKS_PER_S))


def signature_of(key: bytes, frame_without_sig: bytes) -> bytes:
    """First 48 bits of SHA-256(key + header + payload + crc + link id + timestamp)."""
    return hashlib.sha256(key + frame_without_sig).digest()[:6]


def frame_timestamp(msgbuf: bytes | bytearray) -> tuple[int, int]:
    """(link_id, timestamp) from the signature block at the end of a signed frame."""
    link_id = msgbuf[-SIGNATURE_BLOCK_LEN]
    lo, hi = struct.unpack("<IH", bytes(msgbuf[-12:-6]))
    return int(link_id), int(lo + (hi << 32))


def verify_frame(
    signing: Any, msgbuf: bytes | bytearray, src_system: int, src_component: int
) -> bool:
    """Signature first, then replay; updates signing.stream_timestamps/timestamp only on success.

    signing: a pymavlink MAVLinkSigning (secret_key, timestamp, stream_timestamps).
    """
    key = signing.secret_key
    if key is None or len(msgbuf) < SIGNATURE_BLOCK_LEN + 12:
        return False
    expected = signature_of(bytes(key), bytes(msgbuf[:-6]))
    if not hmac.compare_digest(expected, bytes(msgbuf[-6:])):
        return False
    link_id, ts = frame_timestamp(msgbuf)
    stream = (link_id, src_system, src_component)
    last = signing.stream_timestamps.get(stream)
    if last is not None:
        if ts <= last:
            return False
    elif ts + NEW_STREAM_WINDOW_TICKS < signing.timestamp:
        return False
    signing.stream_timestamps[stream] = ts
    signing.timestamp = max(int(signing.timestamp), ts)
    return True


@dataclass(frozen=True, slots=True)
class SigningRecord:
    """What is persisted across restarts.

    tx_reserved: no outgoing frame has used, or will use before the next save, a timestamp
    at or above this value; the next start begins above it.
    rx: last accepted timestamp per incoming stream "link/system/component" (so frames
    replayed after a restart are still refused).
    """

    tx_reserved: int = 0
    rx: dict[str, int] = field(default_factory=dict)

    def to_json(self) -> str:
        return json.dumps({"version": 1, "tx_reserved": self.tx_reserved, "rx": self.rx})

    @staticmethod
    def from_json(text: str) -> SigningRecord:
        """Parse; raises ValueError naming what is wrong."""
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"signing timestamp state is not JSON: {exc}") from exc
        if not isinstance(doc, dict) or doc.get("version") != 1:
            raise ValueError("signing timestamp state: expected an object with version 1")
        tx = doc.get("tx_reserved")
        rx = doc.get("rx", {})
        if not isinstance(tx, int) or not 0 <= tx <= MAX_TIMESTAMP:
            raise ValueError(f"signing timestamp state: tx_reserved must be 0..2^48-1, got {tx!r}")
        if not isinstance(rx, dict) or not all(
            isinstance(k, str) and isinstance(v, int) for k, v in rx.items()
        ):
            raise ValueError("signing timestamp state: rx must map stream names to integers")
        return SigningRecord(tx_reserved=tx, rx=dict(rx))


def stream_name(stream: tuple[int, int, int]) -> str:
    return "/".join(str(x) for x in stream)


def parse_stream_name(name: str) -> tuple[int, int, int] | None:
    parts = name.split("/")
    if len(parts) != 3 or not all(p.isdigit() for p in parts):
        return None
    a, b, c = (int(p) for p in parts)
    return a, b, c


def start_timestamp(record: SigningRecord | None, unix_now_s: float) -> int:
    """First outgoing timestamp after a start: above both the clock and the last reservation."""
    reserved = 0 if record is None else record.tx_reserved
    return max(ticks_from_unix(unix_now_s), reserved + 1)
