from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import ValidationError

from service.guidance.settings import MavlinkSettings, parse_signing_key

KEY_HEX = "00112233445566778899aabbccddeeff" * 2


def test_defaults() -> None:
    s = MavlinkSettings()
    assert s.urls == [] and s.profiles == ["gps_input"] and s.rate_hz == 10.0
    assert s.max_age_s == 0.15 and s.rearm_holdoff_s == 2.0 and s.link_timeout_s == 3.0
    assert not s.arm_on_valid and s.require_signing


@pytest.mark.parametrize(
    "url",
    [
        "udpout:127.0.0.1:14550",
        "udpin:0.0.0.0:14551",
        "tcp:localhost:5760",
        "/dev/ttyACM0:921600",
        "/dev/ttyUSB0",
        "tcpin:0.0.0.0:5760",
    ],
)
def test_accepts_mavutil_urls(url: str) -> None:
    assert MavlinkSettings(urls=[url]).urls == [url]


@pytest.mark.parametrize(
    "kwargs,field",
    [
        ({"urls": ["http://x"]}, "urls"),
        ({"urls": ["udpout:1.2.3.4:1", "udpout:1.2.3.4:1"]}, "urls"),
        ({"profiles": ["gps"]}, "profiles"),
        ({"profiles": []}, "profiles"),
        ({"profiles": ["odometry", "odometry"]}, "profiles"),
        ({"rate_hz": 2.0}, "rate_hz"),
        ({"rate_hz": 100.0}, "rate_hz"),
        ({"max_age_s": 0.0}, "max_age_s"),
        ({"max_age_s": 2.0}, "max_age_s"),
        ({"rearm_holdoff_s": -1.0}, "rearm_holdoff_s"),
        ({"link_timeout_s": 0.1}, "link_timeout_s"),
        ({"source_system": 0}, "source_system"),
        ({"signing_timestamp_save_s": 120.0}, "signing_timestamp_save_s"),
        ({"bogus": 1}, "bogus"),
    ],
    ids=lambda v: str(v) if isinstance(v, str) else None,
)
def test_bad_values_name_the_field(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(ValidationError) as exc:
        MavlinkSettings(**kwargs)
    assert field in str(exc.value)


def test_timestamp_path_next_to_key(tmp_path: Path) -> None:
    s = MavlinkSettings(signing_key_file=tmp_path / "k.hex")
    assert s.timestamp_path() == tmp_path / "k.hex.timestamp"
    s2 = MavlinkSettings(signing_timestamp_file=tmp_path / "ts.json")
    assert s2.timestamp_path() == tmp_path / "ts.json"
    assert MavlinkSettings().timestamp_path() is None


def test_parse_key() -> None:
    assert parse_signing_key(f"  {KEY_HEX}\n", "test") == bytes.fromhex(KEY_HEX)


@pytest.mark.parametrize(
    "text",
    [KEY_HEX[:-2], KEY_HEX + "00", "zz" + KEY_HEX[2:], ""],
    ids=["short", "long", "non-hex", "empty"],
)
def test_bad_key_message_names_source_not_content(text: str) -> None:
    with pytest.raises(ValueError, match="expected 64 hex characters") as exc:
        parse_signing_key(text, "file k.hex")
    assert "file k.hex" in str(exc.value)
    assert text[4:20] not in str(exc.value) or not text
