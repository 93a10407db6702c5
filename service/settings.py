"""The station's one settings tree: a YAML file, then environment overrides.

Every field has bounds and a description; unknown keys are refused (`extra="forbid"`) so a
typo in a config file is an error that names the field, never a silently ignored value.

Environment overrides: `RUNWAY_TRACKER_<SECTION>__<FIELD>` (nested with `__`, values parsed
as YAML scalars/lists), e.g. `RUNWAY_TRACKER_SERVER__PORT=8081`,
`RUNWAY_TRACKER_CAMERA__SOURCE=rtsp://cam/stream`. `RUNWAY_TRACKER_TOKEN` sets the control
token (`server.token`). Only variables whose first component names a section are read, so
other `RUNWAY_TRACKER_*` variables (the MAVLink signing key) are left to their owners.

With no file at all the defaults run the built-in simulated camera on an embedded sample
station: `runway-tracker serve` then shows a working dashboard with no hardware.
"""

from __future__ import annotations

import ipaddress
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    SecretStr,
    ValidationError,
    field_validator,
    model_validator,
)

from calibration.station import Station, rotation_enu_from_camera
from service.errors import ConfigError
from service.guidance.settings import MavlinkSettings

ENV_PREFIX = "RUNWAY_TRACKER_"
TOKEN_ENV = "RUNWAY_TRACKER_TOKEN"
SIM_SOURCE = "sim"

# A sample site for the simulated camera: camera 60 m left of the centreline abeam the
# threshold, looking down the approach (bearing 250 deg, reciprocal of runway 070), 2 m up.
DEFAULT_STATION: dict[str, Any] = {
    "name": "sample station (simulated camera)",
    "camera_pose": {
        "position": {"lat_deg": 35.0, "lon_deg": 127.0, "height_m": 52.0},
        "rotation_enu_from_camera": None,  # filled from angles below
    },
    "runway": {
        "threshold": {"lat_deg": 35.0, "lon_deg": 127.0, "height_m": 50.0},
        "heading_deg": 70.0,
        "glide_path_deg": 3.0,
        "threshold_crossing_height_m": 15.0,
        "length_m": 800.0,
        "width_m": 20.0,
    },
    "geoid_separation_m": 0.0,
}


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class ServerSettings(_Section):
    host: Annotated[
        str,
        Field(
            min_length=1,
            max_length=253,
            description="address to bind; 127.0.0.1 (loopback only) unless told otherwise",
        ),
    ] = "127.0.0.1"
    port: Annotated[int, Field(ge=1, le=65535, description="TCP port of the HTTP API")] = 8080
    token: Annotated[
        SecretStr | None,
        Field(
            description="bearer token for control routes (min 16 characters); "
            "RUNWAY_TRACKER_TOKEN overrides it; none = control routes refused",
        ),
    ] = None
    cors_origins: Annotated[
        list[str],
        Field(
            max_length=32,
            description="explicit allowlist of browser origins (scheme://host[:port]) that may "
            "call the API and open the websocket from another origin; '*' is refused",
        ),
    ] = []
    protect_streams: Annotated[
        bool,
        Field(description="also require the token for /ws/track and /api/video (?token=...)"),
    ] = False
    max_body_bytes: Annotated[
        int, Field(ge=1024, le=1 << 20, description="largest JSON request body, bytes (413)")
    ] = 64 * 1024
    max_upload_bytes: Annotated[
        int,
        Field(ge=1024, le=32 << 20, description="largest multipart upload (image), bytes (413)"),
    ] = 8 << 20
    video_fps: Annotated[
        float, Field(ge=0.5, le=60, description="frame rate cap of the MJPEG stream, 1/s")
    ] = 15.0
    video_max_width_px: Annotated[
        int, Field(ge=160, le=3840, description="MJPEG frames wider than this are scaled down")
    ] = 1280
    video_jpeg_quality: Annotated[
        int, Field(ge=30, le=95, description="JPEG quality of the MJPEG stream")
    ] = 80
    history_s: Annotated[
        float, Field(ge=1, le=3600, description="seconds of track kept for /api/track/history")
    ] = 180.0
    max_clients: Annotated[
        int, Field(ge=1, le=256, description="concurrent websocket + video clients")
    ] = 32
    stale_after_s: Annotated[
        float,
        Field(
            gt=0,
            le=10,
            description=(
                "a track output older than this is reported invalid (camera stalled); "
                "0.15 s matches the uplink's send deadline, so the API never shows as valid "
                "what the uplink would refuse"
            ),
        ),
    ] = 0.15
    web_dir: Annotated[
        Path | None, Field(description="dashboard folder; default: web/ beside the package")
    ] = None

    @field_validator("host")
    @classmethod
    def _check_host(cls, v: str) -> str:
        try:
            ipaddress.ip_address(v)
        except ValueError:
            if v != "localhost" and not all(p.isalnum() or "-" in p for p in v.split(".")):
                raise ValueError(f"must be an IP address or host name, got {v!r}") from None
        return v

    @field_validator("token")
    @classmethod
    def _check_token(cls, v: SecretStr | None) -> SecretStr | None:
        if v is not None and len(v.get_secret_value()) < 16:
            raise ValueError("must be at least 16 characters")
        return v

    @field_validator("cors_origins")
    @classmethod
    def _check_origins(cls, v: list[str]) -> list[str]:
        for o in v:
            if o == "*" or "://" not in o or o.endswith("/"):
                raise ValueError(
                    f"each origin must be scheme://host[:port] with no path, got {o!r}"
                )
        return v


class CameraSettings(_Section):
    source: Annotated[
        str,
        Field(
            min_length=1,
            max_length=2048,
            description="'sim' (built-in simulated camera), a video file, an image folder, "
            "a V4L2 device index, or an rtsp:// / http:// URL",
        ),
    ] = SIM_SOURCE
    camera_file: Annotated[
        Path | None,
        Field(
            description="camera intrinsics file (OpenCV FileStorage or ROS); required "
            "unless source is 'sim'"
        ),
    ] = None
    fps: Annotated[
        float,
        Field(ge=0, le=240, description="frame rate for image folders / pacing; 0 = source's"),
    ] = 0.0
    realtime: Annotated[
        bool, Field(description="pace file and folder sources at their frame rate")
    ] = True
    loop: Annotated[bool, Field(description="restart a file or folder at its end")] = True
    read_deadline_s: Annotated[
        float, Field(ge=0.02, le=30, description="longest wait for one frame before a read fails")
    ] = 0.25
    retry_initial_s: Annotated[
        float, Field(ge=0.01, le=10, description="first wait before reopening a dead source")
    ] = 0.05
    retry_max_s: Annotated[
        float, Field(ge=0.05, le=60, description="cap of the exponential reopen backoff")
    ] = 0.5
    hang_s: Annotated[
        float,
        Field(ge=0.1, le=120, description="a read blocked this long is abandoned and reopened"),
    ] = 1.5
    stale_after_s: Annotated[
        float,
        Field(gt=0, le=60, description="camera unhealthy when no frame arrived for this long"),
    ] = 1.0
    sim_scenario: Annotated[
        str, Field(min_length=1, max_length=64, description="scenario of the simulated camera")
    ] = "approach"
    sim_seed: Annotated[int, Field(ge=0, le=2**31 - 1, description="seed of the simulation")] = 0
    sim_start_range_m: Annotated[
        float | None,
        Field(
            ge=50,
            le=20000,
            description="range at which the simulated approach starts (None: the scenario's)",
        ),
    ] = None

    @model_validator(mode="after")
    def _check_backoff(self) -> CameraSettings:
        if self.retry_max_s < self.retry_initial_s:
            raise ValueError(
                f"retry_max_s ({self.retry_max_s}) must be >= retry_initial_s "
                f"({self.retry_initial_s})"
            )
        return self


class ChainSettings(_Section):
    wingspan_m: Annotated[
        float, Field(gt=0.1, le=100, description="known wingspan of the aircraft, metres")
    ] = 8.5
    fin_arm_m: Annotated[
        float | None,
        Field(
            gt=0,
            le=100,
            description="aircraft model: wing tips to the top of the fin, metres; turns on the "
            "crab measurement from the fin (null: off, paper B's cos psi only; then no crab is "
            "measured: spans with the fuselage off the middle of the tips are refused and the "
            "protection level allows for an unseen crab of up to unmeasured_crab_deg, "
            "docs/core.md session 16)",
        ),
    ] = None
    unmeasured_crab_deg: Annotated[
        float,
        Field(
            ge=0,
            le=45,
            description="without the aircraft model (fin_arm_m null) the crab is not "
            "measured: the protection level allows for the range error of a crab up to this "
            "many degrees (1 / cos - 1 of the range; 15 covers a 20 deg crab on the simulator, "
            "docs/core.md session 16). Raise it for a site with strong crosswinds, or configure "
            "fin_arm_m; unused with fin_arm_m",
        ),
    ] = 15.0
    tip_chord_m: Annotated[
        float,
        Field(
            ge=0,
            le=20,
            description="aircraft model: wing chord at the tips, metres (0: not modelled); must "
            "be shorter than the wingspan",
        ),
    ] = 0.0
    speed_range_mps: Annotated[
        tuple[Annotated[float, Field(ge=0, le=300)], Annotated[float, Field(ge=0, le=300)]],
        Field(
            description="the aircraft's flying speeds, [min, max] m/s: a track confidently "
            "outside them, or without evidence of flying faster than min, is not valid. The "
            "default is any flying object; the aircraft's own (e.g. [20, 45] for one that "
            "approaches at 30 m/s) also catches a track whose range is scaled by a wrong "
            "span (docs/core.md, session 14)",
        ),
    ] = (8.0, 120.0)
    alert_limit_m: Annotated[
        float,
        Field(
            gt=0,
            le=1000,
            description="integrity alert limit: guidance invalid when the "
            "protection level exceeds it, metres",
        ),
    ] = 40.0
    sun: Annotated[
        Literal["auto", "off"],
        Field(
            description="the sun's direction for the tip chord's sunlit near tip (used when "
            "tip_chord_m > 0): 'auto' = the simulator's own sun with camera.source 'sim', "
            "otherwise computed from the station file's camera position and the UTC clock "
            "(refreshed every minute; unknown without a station_file); 'off' = never (the "
            "chain then uses its constant seen fraction)",
        ),
    ] = "auto"

    @model_validator(mode="after")
    def _check_speed_range(self) -> ChainSettings:
        lo, hi = self.speed_range_mps
        if not lo < hi:
            raise ValueError(
                f"speed_range_mps must be [min, max] m/s with min < max, "
                f"got {list(self.speed_range_mps)}"
            )
        return self

    @model_validator(mode="after")
    def _check_tip_chord(self) -> ChainSettings:
        if self.tip_chord_m >= self.wingspan_m:
            raise ValueError(
                f"tip_chord_m ({self.tip_chord_m}) must be shorter than wingspan_m "
                f"({self.wingspan_m})"
            )
        return self


class RecorderSettings(_Section):
    enabled: Annotated[bool, Field(description="record tracks to SQLite")] = True
    path: Annotated[Path, Field(description="SQLite database file of recorded sessions")] = Path(
        "recordings/station.sqlite"
    )
    auto_session: Annotated[
        bool,
        Field(
            description="open a session when a track is confirmed and close it after "
            "end_after_s without one (one session per approach)"
        ),
    ] = True
    end_after_s: Annotated[
        float, Field(ge=0.5, le=600, description="track absent this long ends the session")
    ] = 10.0
    record_frames: Annotated[
        bool, Field(description="also record camera frames as video segments (for replay)")
    ] = False
    segment_s: Annotated[
        float, Field(ge=1, le=3600, description="length of one recorded video segment, s")
    ] = 60.0


class Settings(_Section):
    """The whole station configuration (what `serve --config FILE` reads)."""

    station_file: Annotated[
        Path | None,
        Field(description="station file (camera pose + runway); none = embedded sample station"),
    ] = None
    server: ServerSettings = ServerSettings()
    camera: CameraSettings = CameraSettings()
    chain: ChainSettings = ChainSettings()
    recorder: RecorderSettings = RecorderSettings()
    mavlink: MavlinkSettings = MavlinkSettings()

    def control_token(self) -> str | None:
        return None if self.server.token is None else self.server.token.get_secret_value()


SECTIONS = ("server", "camera", "chain", "recorder", "mavlink")


def _env_overrides(environ: Mapping[str, str]) -> dict[str, Any]:
    """RUNWAY_TRACKER_SECTION__FIELD[__SUB] -> nested dict; values parsed as YAML."""
    out: dict[str, Any] = {}
    for key, raw in environ.items():
        if not key.startswith(ENV_PREFIX):
            continue
        parts = key[len(ENV_PREFIX) :].lower().split("__")
        if key == TOKEN_ENV:
            parts = ["server", "token"]
        elif parts[0] == "station_file" and len(parts) == 1:
            pass
        elif parts[0] not in SECTIONS or len(parts) < 2:
            continue
        try:
            value = raw if parts[-1] == "token" else yaml.safe_load(raw)
        except yaml.YAMLError as exc:
            raise ConfigError(f"environment {key}: not a YAML value: {exc}") from exc
        node = out
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = raw if value is None else value
    return out


def _merge(base: dict[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    merged = dict(base)
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(merged.get(k), dict):
            merged[k] = _merge(merged[k], v)
        else:
            merged[k] = v
    return merged


def describe_validation_error(exc: ValidationError, where: str) -> str:
    """One line per bad field: 'where: field 'server.port': must be <= 65535 (got 70000)'."""
    lines = []
    for err in exc.errors():
        field = ".".join(str(x) for x in err["loc"]) or "(top level)"
        got = err.get("input")
        got_txt = "" if isinstance(got, dict) else f" (got {got!r})"
        if err["type"] == "extra_forbidden":
            lines.append(f"{where}: unknown field '{field}'")
        else:
            lines.append(f"{where}: field '{field}': {err['msg']}{got_txt}")
    return "; ".join(lines)


def load_settings(
    path: str | Path | None = None,
    environ: Mapping[str, str] | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> Settings:
    """Read the YAML file (optional), apply environment overrides, then `overrides` (the
    command line's options, nested like the file), validate.

    Raises ConfigError naming the file or variable, the field and its allowed range.
    """
    doc: dict[str, Any] = {}
    where = "defaults"
    if path is not None:
        p = Path(path)
        where = str(p)
        if not p.is_file():
            raise ConfigError(f"config file not found: {p}")
        try:
            loaded = yaml.safe_load(p.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
            why = " ".join(str(exc).split())
            raise ConfigError(f"config file {p} is not readable YAML: {why}") from exc
        if loaded is None:
            loaded = {}
        if not isinstance(loaded, dict):
            raise ConfigError(
                f"config file {p}: expected a mapping of sections, got {type(loaded).__name__}"
            )
        doc = loaded
    env = _env_overrides({} if environ is None else environ)
    if env:
        where += " + environment"
    if overrides:
        where += " + command line"
    try:
        return Settings.model_validate(_merge(_merge(doc, env), overrides or {}))
    except ValidationError as exc:
        raise ConfigError(describe_validation_error(exc, where)) from exc


def default_station() -> Station:
    """The embedded sample station (camera beside the threshold, looking up the approach)."""
    doc = _merge(DEFAULT_STATION, {})
    doc["camera_pose"] = dict(doc["camera_pose"])
    # Camera looks towards the approach (reciprocal of the runway heading), 3 deg up.
    az = (float(DEFAULT_STATION["runway"]["heading_deg"]) + 180.0) % 360.0
    doc["camera_pose"]["rotation_enu_from_camera"] = rotation_enu_from_camera(az, 3.0, 0.0).tolist()
    return Station.model_validate(doc)


SourceKind = Literal["sim", "file", "folder", "device", "url"]


def source_kind(source: str) -> SourceKind:
    """Classify CameraSettings.source; the adapter that opens it decides the details."""
    if source == SIM_SOURCE:
        return "sim"
    if "://" in source:
        return "url"
    if source.isdigit():
        return "device"
    if Path(source).is_dir():
        return "folder"
    return "file"
