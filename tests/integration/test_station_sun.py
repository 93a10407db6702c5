"""The station's sun (settings `chain.sun`) reaches the chain's cfg.sun_cam: the real app under
real uvicorn on the simulated camera and on a video file with a surveyed station file, the
runtime's once-a-minute refresh on the wall clock, and the off / unknown cases."""

from __future__ import annotations

import datetime as dt
import math
import threading
from pathlib import Path
from types import TracebackType
from typing import Self

import cv2
import numpy as np
import pytest
from fastapi import FastAPI

from calibration.camera_file import CameraIntrinsics, save_opencv_camera
from calibration.station import (
    CameraPose,
    GeodeticPoint,
    camera_up,
    rotation_enu_from_camera,
    save_station,
)
from service.api.context import StationContext
from service.api.wiring import open_station
from service.frame import Frame
from service.geometry.sun import SunDirection, solar_az_el_deg, sun_direction, sun_in_camera
from service.pipeline import ChainConfig
from service.runtime import Runtime, SunFeed
from service.settings import default_station
from service.sim.scenario import make_scenario
from service.sim.site import build_station
from tests.e2e.station_server import Station, make_settings, running_station, wait_until

SIZE_WH = (320, 240)


def _noon_station(path: Path) -> CameraPose:
    """A station on the equator at the longitude where it is about solar noon now (the sun
    stands >= 60 deg up there whatever the date), camera looking west, 3 deg up."""
    now = dt.datetime.now(dt.UTC)
    hours = now.hour + now.minute / 60.0
    lon = (12.0 - hours) * 15.0
    lon = (lon + 180.0) % 360.0 - 180.0
    base = default_station()
    pose = CameraPose(
        position=GeodeticPoint(lat_deg=0.0, lon_deg=lon, height_m=20.0),
        rotation_enu_from_camera=rotation_enu_from_camera(270.0, 3.0, 0.0).tolist(),
    )
    runway = base.runway.model_copy(
        update={"threshold": GeodeticPoint(lat_deg=0.0, lon_deg=lon, height_m=18.0)}
    )
    save_station(path, base.model_copy(update={"camera_pose": pose, "runway": runway}))
    return pose


def _video(path: Path) -> Path:
    w = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), 30.0, SIZE_WH)
    for i in range(30):
        w.write(np.full((SIZE_WH[1], SIZE_WH[0], 3), 120 + i % 3, np.uint8))
    w.release()
    return path


def _runtime(st: Station) -> Runtime:
    """The running app's Runtime (the test looks inside the real app it started)."""
    assert st.server is not None
    app = st.server.config.app
    assert isinstance(app, FastAPI)
    ctx = app.state.station
    assert isinstance(ctx, StationContext)
    return ctx.runtime


def test_simulated_camera_gives_the_chain_the_scenarios_sun(tmp_path: Path) -> None:
    settings = make_settings(tmp_path, chain={"tip_chord_m": 0.9, "fin_arm_m": 3.83})
    sc = make_scenario(settings.camera.sim_scenario, seed=settings.camera.sim_seed)
    lt = sc.lighting
    want = sun_direction(build_station(sc).camera_pose, lt.sun_azimuth_deg, lt.sun_elevation_deg)
    assert want.sun_cam is not None
    with running_station(settings) as st:
        h = wait_until(lambda: st.get_json("/api/health"), 20, "health")
        cfg = _runtime(st)._state.cfg
    sun = h["sun"]
    assert sun["source"] == "simulator" and sun["known"] is True and sun["above_horizon"]
    assert sun["azimuth_deg"] == pytest.approx(lt.sun_azimuth_deg)
    assert sun["elevation_deg"] == pytest.approx(lt.sun_elevation_deg)
    assert cfg.sun_cam == pytest.approx(want.sun_cam, abs=1e-12)
    assert cfg.tip_chord_m == 0.9  # the chain that uses it


def test_video_source_gets_the_sites_sun_at_the_utc_clock(tmp_path: Path) -> None:
    station = tmp_path / "site.yaml"
    pose = _noon_station(station)
    cam = tmp_path / "cam.yaml"
    save_opencv_camera(cam, CameraIntrinsics.from_fov(*SIZE_WH, 20.0))
    settings = make_settings(
        tmp_path,
        camera={"source": str(_video(tmp_path / "v.avi")), "camera_file": str(cam)},
        chain={"tip_chord_m": 0.9},
    )
    settings = settings.model_copy(update={"station_file": station})
    with running_station(settings) as st:
        h = wait_until(lambda: st.get_json("/api/health"), 20, "health")
        cfg = _runtime(st)._state.cfg
    sun = h["sun"]
    assert sun["source"] == "clock" and sun["known"] is True and sun["above_horizon"]
    when = dt.datetime.fromtimestamp(sun["updated_unix_s"], dt.UTC)
    assert abs((when - dt.datetime.now(dt.UTC)).total_seconds()) < 600  # the wall clock
    az, el = solar_az_el_deg(pose.position, when)
    assert el > 60.0  # near noon on the equator: the real sun, not some other clock's
    assert sun["azimuth_deg"] == pytest.approx(az, abs=1e-9)
    assert sun["elevation_deg"] == pytest.approx(el, abs=1e-9)
    assert cfg.sun_cam == pytest.approx(sun_in_camera(pose, az, el), abs=1e-12)


def test_sun_off_and_unknown_leave_the_chain_without_a_sun(tmp_path: Path) -> None:
    off = make_settings(tmp_path, chain={"sun": "off"}, recorder={"enabled": False})
    with open_station(off) as parts:
        assert parts.runtime.chain.sun_cam is None
        assert parts.runtime.health()["sun"]["source"] == "off"
        # the filter's vertical is the surveyed pose's (the simulated camera looks 2 deg up)
        up = parts.runtime.chain.tracker.up_cam  # type: ignore[attr-defined]
        assert up == pytest.approx(camera_up(parts.runtime.station.camera_pose), abs=1e-12)
        assert up[2] > 0.01
    cam = tmp_path / "cam.yaml"
    save_opencv_camera(cam, CameraIntrinsics.from_fov(*SIZE_WH, 20.0))
    video = _video(tmp_path / "v.avi")
    no_site = make_settings(
        tmp_path,
        camera={"source": str(video), "camera_file": str(cam)},
        recorder={"enabled": False},
    )
    with open_station(no_site) as parts:
        s = parts.runtime.health()["sun"]
        assert parts.runtime.chain.sun_cam is None
        assert s["source"] == "unknown" and s["known"] is False and "station_file" in s["note"]


def test_bad_sun_setting_names_the_field(tmp_path: Path) -> None:
    from service.errors import ConfigError  # noqa: PLC0415
    from service.settings import load_settings  # noqa: PLC0415

    p = tmp_path / "c.yaml"
    p.write_text("chain:\n  sun: sometimes\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"chain\.sun"):
        load_settings(p)


class _Frames:
    """A finite FrameSource whose every read advances a fake UTC wall clock by step_s."""

    def __init__(self, n: int, step_s: float) -> None:
        self.n, self.step_s, self.i = n, step_s, 0
        self.wall_s = 1_750_000_000.0
        self.lock = threading.Lock()

    size_wh = SIZE_WH
    nominal_fps = 30.0
    corrupt_frames = 0

    def wall(self) -> float:
        with self.lock:
            return self.wall_s

    def read(self) -> Frame | None:
        if self.i >= self.n:
            return None
        with self.lock:
            if self.i > 0:
                self.wall_s += self.step_s
        img = np.full((SIZE_WH[1], SIZE_WH[0]), 100, np.uint8)
        f = Frame(img, self.i / 30.0, self.i)
        self.i += 1
        return f

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self, t: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        return None


def _run(src: _Frames, feed: SunFeed) -> Runtime:
    rt = Runtime(
        camera=CameraIntrinsics.from_fov(*SIZE_WH, 20.0),
        station=default_station(),
        chain=ChainConfig(wingspan_m=8.5, tip_chord_m=0.9),
        source=src,
        alert_limit_m=40.0,
        clock_unix=src.wall,
        sun=feed,
    )
    rt.start()
    assert rt._thread is not None
    rt._thread.join(60)
    assert not rt.running
    return rt


def test_runtime_refreshes_the_sun_once_a_minute_of_wall_clock() -> None:
    asked: list[float] = []

    def at(t_unix_s: float) -> SunDirection:
        asked.append(t_unix_s)
        el = 10.0 + (t_unix_s - 1_750_000_000.0) / 60.0  # a sun that climbs 1 deg a minute
        return SunDirection(180.0, el, (0.0, -math.sin(math.radians(el)), 0.5))

    src = _Frames(n=14, step_s=10.0)  # 0 .. 130 s of wall clock
    rt = _run(src, SunFeed("clock", at, refresh_s=60.0))
    t0 = 1_750_000_000.0
    assert asked == [t0, t0 + 60.0, t0 + 120.0]  # at start, then each minute
    el = 12.0
    assert rt._state.cfg.sun_cam == pytest.approx((0.0, -math.sin(math.radians(el)), 0.5))
    assert rt.chain.sun_cam == rt._state.cfg.sun_cam
    assert rt.health()["sun"]["elevation_deg"] == pytest.approx(el)


def test_a_failing_sun_is_unknown_and_the_station_goes_on() -> None:
    def at(t_unix_s: float) -> SunDirection:
        raise ValueError("no sun today")

    src = _Frames(n=5, step_s=100.0)
    rt = _run(src, SunFeed("clock", at))
    assert rt._state.cfg.sun_cam is None
    sun = rt.health()["sun"]
    assert sun["known"] is False and "no sun today" in sun["note"]
    assert rt.timing_stats()["frames"] == 5 and rt.timing_stats()["step_errors"] == 0
