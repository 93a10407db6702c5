"""The sun for `runway-tracker track`: `--station STATION.yaml` with `--sun-az-el AZ,EL` or
`--start-utc ISO8601`.

The span model's tip chord (service.pipeline.ChainConfig.sun_cam, paper B section 3.4 and
service.tracking.heading) needs the sun's direction in the camera frame to know when the near
wing tip's side face is sunlit. A video file carries no site and, in general, no calendar
time, so the command is told:

- `--sun-az-el AZ,EL`: the sun's azimuth (degrees clockwise from true north) and elevation
  (degrees above the horizon, ENU) for the whole clip;
- `--start-utc ISO8601`: the UTC time of the video's first frame (an offset such as +02:00
  is converted; no offset means UTC); each frame's time is that plus the container's frame
  time since the first frame, and the sun is computed at the station file's camera position
  (service.geometry.sun, astral), again every REFRESH_S of video (0.25 deg of sun).

Both need `--station` for the surveyed camera pose. A sun on or below the horizon lights no
face: the chain then uses its constant seen fraction. Bad values raise InputError naming the
option (the CLI's one-line message, exit 2).
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as dt
import math
from dataclasses import dataclass
from typing import Any

from calibration.errors import StationFileError
from calibration.station import CameraPose, load_station
from service.errors import InputError
from service.geometry.sun import SunDirection, sun_at, sun_direction
from service.pipeline import ChainState

REFRESH_S = 60.0  # video seconds between two sun computations (the sun moves 0.25 deg/min)


def add_sun_options(p: Any) -> None:
    """The track command's sun options (see the module docstring)."""
    p.add_argument(
        "--station",
        default=None,
        metavar="STATION.yaml",
        help="station file (the surveyed camera pose and site), for --sun-az-el or --start-utc",
    )
    sun = p.add_mutually_exclusive_group()
    sun.add_argument(
        "--sun-az-el",
        default=None,
        metavar="AZ,EL",
        help="the sun's azimuth (deg clockwise from true north) and elevation (deg) for the "
        "whole clip: the tip chord model then knows when the near wing tip is sunlit",
    )
    sun.add_argument(
        "--start-utc",
        default=None,
        metavar="ISO8601",
        help="UTC time of the video's first frame (e.g. 2026-06-21T14:30:00Z): the sun is "
        "computed at the station's site from the frames' times (again every minute of video)",
    )


@dataclass
class VideoSun:
    """The sun over a clip: fixed (start_utc None) or at start_utc + the frame's time since
    the first frame, recomputed every refresh_s of video. current: the latest direction;
    computed: how many times it was computed."""

    pose: CameraPose
    current: SunDirection
    start_utc: dt.datetime | None = None
    refresh_s: float = REFRESH_S
    t0_s: float | None = None
    last_s: float | None = None
    computed: int = 1

    def update(self, state: ChainState, t_s: float) -> ChainState:
        """`state` with cfg.sun_cam at the frame time t_s (seconds, the source's clock)."""
        if self.t0_s is None or self.last_s is None:
            self.t0_s = self.last_s = t_s  # the first frame: start_utc's sun, already known
        elif self.start_utc is not None and abs(t_s - self.last_s) >= self.refresh_s:
            self.last_s = t_s
            when = self.start_utc + dt.timedelta(seconds=t_s - self.t0_s)
            self.current = sun_at(self.pose, when)
            self.computed += 1
        if state.cfg.sun_cam == self.current.sun_cam:
            return state
        return dataclasses.replace(
            state, cfg=dataclasses.replace(state.cfg, sun_cam=self.current.sun_cam)
        )


def parse_sun(args: argparse.Namespace) -> VideoSun | None:
    """The VideoSun from --station / --sun-az-el / --start-utc (None: no sun given);
    InputError naming the option when a value is bad or --station is missing."""
    az_el, start = getattr(args, "sun_az_el", None), getattr(args, "start_utc", None)
    station = getattr(args, "station", None)
    if az_el is None and start is None:
        if station is not None:
            raise InputError("--station is used with --sun-az-el or --start-utc only")
        return None
    opt = "--sun-az-el" if az_el is not None else "--start-utc"
    if station is None:
        raise InputError(f"{opt} needs --station STATION.yaml (the surveyed camera pose)")
    # the angles and the time first: a bad value is named before the file is read
    angles = parse_az_el(az_el) if az_el is not None else None
    when = parse_start_utc(start) if start is not None else None
    try:
        pose = load_station(station).camera_pose
    except StationFileError as exc:
        raise InputError(f"--station: {exc}") from exc
    if angles is not None:
        return VideoSun(pose, sun_direction(pose, *angles))
    assert when is not None
    return VideoSun(pose, sun_at(pose, when), start_utc=when)


def parse_az_el(text: str) -> tuple[float, float]:
    """(azimuth_deg, elevation_deg) from 'AZ,EL'; InputError naming --sun-az-el."""
    parts = text.split(",")
    vals = [_finite(p) for p in parts] if len(parts) == 2 else []
    if not (
        len(vals) == 2
        and vals[0] is not None
        and vals[1] is not None
        and 0.0 <= vals[0] <= 360.0
        and -90.0 <= vals[1] <= 90.0
    ):
        raise InputError(
            "--sun-az-el must be AZ,EL in degrees (azimuth 0-360 clockwise from north, "
            f"elevation -90 to 90), got {text!r}"
        )
    return vals[0], vals[1]


def parse_start_utc(text: str) -> dt.datetime:
    """The aware UTC datetime of an ISO 8601 time (no offset: UTC); InputError naming
    --start-utc."""
    try:
        when = dt.datetime.fromisoformat(text.strip())
    except ValueError:
        raise InputError(
            f"--start-utc must be an ISO 8601 time such as 2026-06-21T14:30:00Z, got {text!r}"
        ) from None
    if when.tzinfo is None:
        when = when.replace(tzinfo=dt.UTC)
    return when.astimezone(dt.UTC)


def sun_summary(sun: VideoSun | None) -> list[str]:
    """The summary's sun line(s), for people."""
    if sun is None:
        return []
    d = sun.current
    where = "below the horizon: not used" if d.sun_cam is None else "given to the chain"
    how = "fixed (--sun-az-el)" if sun.start_utc is None else f"computed {sun.computed}x"
    return [
        f"sun (last frame)    az {d.azimuth_deg:.1f} deg, el {d.elevation_deg:.1f} deg, "
        f"{where}; {how}"
    ]


def _finite(text: str) -> float | None:
    try:
        v = float(text)
    except ValueError:
        return None
    return v if math.isfinite(v) else None
