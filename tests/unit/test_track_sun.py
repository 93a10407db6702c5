"""The track command's sun over a clip (service.commands.track_sun): fixed, or recomputed from
--start-utc and the frames' times every minute of video; the option parsers."""

from __future__ import annotations

import datetime as dt

import pytest

from calibration.camera_file import CameraIntrinsics
from service.commands.track_sun import VideoSun, parse_az_el, parse_start_utc
from service.errors import InputError
from service.geometry.sun import sun_at, sun_direction
from service.pipeline import ChainConfig, initial_state
from service.settings import default_station

POSE = default_station().camera_pose
START = dt.datetime(2026, 6, 21, 3, 0, tzinfo=dt.UTC)


def test_start_utc_sun_follows_the_frame_times_each_minute() -> None:
    sun = VideoSun(POSE, sun_at(POSE, START), start_utc=START)
    state = initial_state(CameraIntrinsics.from_fov(320, 240, 20.0), ChainConfig(wingspan_m=8.5))
    t_first = 12.5  # container times need not start at 0
    got = []
    for t in (0.0, 30.0, 59.9, 60.0, 100.0, 150.0, 3600.0):
        state = sun.update(state, t_first + t)
        got.append((t, sun.computed, state.cfg.sun_cam))
    assert [c for _, c, _ in got] == [1, 1, 1, 2, 2, 3, 4]
    for t_at, idx in ((0.0, 0), (60.0, 3), (150.0, 5), (3600.0, 6)):
        want = sun_at(POSE, START + dt.timedelta(seconds=t_at)).sun_cam
        assert got[idx][2] == pytest.approx(want, abs=1e-12)
    # an hour later the sun has moved by about 15 deg of hour angle
    a, b = got[0][2], got[6][2]
    assert a is not None and b is not None and a != pytest.approx(b, abs=0.05)


def test_fixed_sun_is_never_recomputed() -> None:
    fixed = sun_direction(POSE, 135.0, 40.0)
    sun = VideoSun(POSE, fixed)
    state = initial_state(CameraIntrinsics.from_fov(320, 240, 20.0), ChainConfig(wingspan_m=8.5))
    for t in (0.0, 61.0, 500.0):
        state = sun.update(state, t)
    assert sun.computed == 1 and state.cfg.sun_cam == fixed.sun_cam


@pytest.mark.parametrize(
    ("text", "want"),
    [("135,40", (135.0, 40.0)), (" 0 , -5.5", (0.0, -5.5)), ("360,90", (360.0, 90.0))],
)
def test_parse_az_el(text: str, want: tuple[float, float]) -> None:
    assert parse_az_el(text) == want


@pytest.mark.parametrize("text", ["", "135", "a,b", "135,40,2", "-1,10", "10,-91", "inf,10"])
def test_parse_az_el_refuses(text: str) -> None:
    with pytest.raises(InputError, match="--sun-az-el"):
        parse_az_el(text)


@pytest.mark.parametrize(
    ("text", "want"),
    [
        ("2026-06-21T03:00:00Z", START),
        ("2026-06-21T03:00:00", START),  # no offset: UTC
        ("2026-06-21T12:00:00+09:00", START),
        ("2026-06-21 03:00:00.500+00:00", START + dt.timedelta(seconds=0.5)),
    ],
    ids=["Z", "naive", "offset", "space-fraction"],
)
def test_parse_start_utc(text: str, want: dt.datetime) -> None:
    got = parse_start_utc(text)
    assert got == want and got.utcoffset() == dt.timedelta(0)


@pytest.mark.parametrize("text", ["", "noon", "2026-02-30T00:00:00Z", "21/06/2026"])
def test_parse_start_utc_refuses(text: str) -> None:
    with pytest.raises(InputError, match="--start-utc"):
        parse_start_utc(text)
