"""MAVLink uplink settings (one branch of the station's pydantic settings tree).

The signing key itself is never a setting: it comes from `signing_key_file` or from the
environment variable RUNWAY_TRACKER_SIGNING_KEY (64 hex characters = 32 bytes), is read only
by the link adapter, and never appears in a repr, a log line, the API or the recorder.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

SIGNING_KEY_ENV = "RUNWAY_TRACKER_SIGNING_KEY"
SIGNING_KEY_BYTES = 32

Profile = Literal["gps_input", "global_position_sensor", "odometry", "landing_target", "deviations"]
PROFILES: tuple[Profile, ...] = (
    "gps_input",
    "global_position_sensor",
    "odometry",
    "landing_target",
    "deviations",
)

# mavutil connection strings this station accepts: udpout:/udpin:/udp:/tcp:/tcpin: HOST:PORT,
# or a serial device with an optional baud rate (DEVICE or DEVICE:BAUD, e.g. /dev/ttyACM0:921600).
_URL_RE = re.compile(
    r"^(?:(?:udpout|udpin|udp|udpbcast|tcp|tcpin):[A-Za-z0-9_.\-\[\]:]*:\d{1,5}"
    r"|(?:/dev/|COM)[A-Za-z0-9_./\-]+(?::\d{3,7})?)$"
)


class MavlinkSettings(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    urls: Annotated[
        list[str],
        Field(
            max_length=8,
            description="mavutil links, e.g. udpout:192.168.1.10:14550, udpin:0.0.0.0:14551, "
            "tcp:host:5760, /dev/ttyUSB0:57600; empty = no uplink",
        ),
    ] = []
    profiles: Annotated[
        list[Profile],
        Field(min_length=1, max_length=5, description="uplink message profiles to send"),
    ] = ["gps_input"]
    rate_hz: Annotated[
        float,
        Field(
            ge=5.0,
            le=50.0,
            description="send rate of each guidance profile, Hz (ArduPilot needs >= 5 Hz for "
            "GPS_INPUT; capped by the camera's frame rate)",
        ),
    ] = 10.0
    signing_key_file: Annotated[
        Path | None,
        Field(description="file holding the 32-byte MAVLink 2 signing key as 64 hex characters"),
    ] = None
    require_signing: Annotated[
        bool,
        Field(
            description="refuse to open the uplink without a signing key (set False only for "
            "bench tests with an unsigned autopilot)"
        ),
    ] = True
    signing_link_id: Annotated[
        int, Field(ge=0, le=255, description="MAVLink 2 signing link id of this station")
    ] = 0
    signing_timestamp_file: Annotated[
        Path | None,
        Field(
            description="file persisting the last signing timestamp so it never goes backwards "
            "after a restart; None = next to the key file (<key>.timestamp)"
        ),
    ] = None
    signing_timestamp_save_s: Annotated[
        float,
        Field(ge=1.0, le=60.0, description="interval between signing-timestamp saves, s"),
    ] = 10.0
    arm_on_valid: Annotated[
        bool,
        Field(description="arm the uplink as soon as guidance is valid (demos and tests)"),
    ] = False
    max_age_s: Annotated[
        float,
        Field(
            gt=0.0,
            le=0.5,
            description="never send guidance whose capture time is older than this at send, s",
        ),
    ] = 0.15
    max_gap_s: Annotated[
        float,
        Field(
            gt=0.0,
            le=5.0,
            description="a gap between consecutive good captures longer than this counts as a "
            "loss (the hold-off starts again), s",
        ),
    ] = 0.5
    rearm_holdoff_s: Annotated[
        float,
        Field(
            ge=0.0,
            le=60.0,
            description="after a loss (invalid guidance, stale data, link loss) guidance "
            "resumes only after this long of continuously valid, confirmed track, s",
        ),
    ] = 2.0
    link_timeout_s: Annotated[
        float,
        Field(gt=0.5, le=30.0, description="vehicle link lost after this long without HEARTBEAT"),
    ] = 3.0
    require_vehicle_link: Annotated[
        bool,
        Field(description="send guidance only while the vehicle's HEARTBEAT is fresh"),
    ] = True
    source_system: Annotated[
        int, Field(ge=1, le=255, description="MAVLink system id of this station")
    ] = 250
    source_component: Annotated[
        int,
        Field(ge=1, le=255, description="MAVLink component id (220 = MAV_COMP_ID_GPS2)"),
    ] = 220
    target_system: Annotated[
        int, Field(ge=0, le=255, description="vehicle system id (0 = broadcast)")
    ] = 1
    target_component: Annotated[
        int, Field(ge=0, le=255, description="vehicle component id (0 = broadcast)")
    ] = 0
    gps_id: Annotated[
        int, Field(ge=0, le=255, description="GPS_INPUT gps_id (0 = first GPS instance)")
    ] = 0
    sensor_id: Annotated[
        int, Field(ge=0, le=255, description="GLOBAL_POSITION_SENSOR / ODOMETRY estimator id")
    ] = 1

    @field_validator("urls")
    @classmethod
    def _check_urls(cls, v: list[str]) -> list[str]:
        for u in v:
            if not _URL_RE.match(u):
                raise ValueError(
                    f"'{u}' is not a mavutil link: expected udpout:HOST:PORT, udpin:HOST:PORT, "
                    "tcp:HOST:PORT, tcpin:HOST:PORT or a serial DEVICE[:BAUD]"
                )
        if len(set(v)) != len(v):
            raise ValueError("duplicate link in urls")
        return v

    @field_validator("profiles")
    @classmethod
    def _check_profiles(cls, v: list[Profile]) -> list[Profile]:
        if len(set(v)) != len(v):
            raise ValueError("duplicate profile")
        return v

    def timestamp_path(self) -> Path | None:
        """Where the signing timestamp is persisted (None when there is nowhere to put it)."""
        if self.signing_timestamp_file is not None:
            return self.signing_timestamp_file
        if self.signing_key_file is not None:
            return self.signing_key_file.with_name(self.signing_key_file.name + ".timestamp")
        return None


def parse_signing_key(text: str, source: str) -> bytes:
    """64 hex characters (surrounding whitespace allowed) -> 32-byte key.

    The message names the source and the expected form, never the content.
    """
    t = text.strip()
    if len(t) != 2 * SIGNING_KEY_BYTES or not re.fullmatch(r"[0-9a-fA-F]+", t):
        raise ValueError(
            f"signing key from {source}: expected {2 * SIGNING_KEY_BYTES} hex characters "
            f"({SIGNING_KEY_BYTES} bytes), got {len(t)} characters"
            + ("" if re.fullmatch(r"[0-9a-fA-F]*", t) else " including non-hex ones")
        )
    return bytes.fromhex(t)
