"""From a Settings tree to running parts: camera source, chain, uplink, recorder, Runtime.

`open_station(settings)` is a context manager: everything it opens (recorder database,
MAVLink links) is closed on exit; the camera is opened and closed by the worker thread.
With `camera.source: sim` the simulator's live camera supplies the intrinsics and the station
(the embedded sample site), so `runway-tracker serve` needs no file at all.

The sun (`chain.sun`, sun_feed): with the simulated camera the scenario's own lighting (the
renderer's sun; the simulator has no calendar), otherwise the sun at the station file's
camera position and the UTC wall clock (service.geometry.sun), which the Runtime refreshes.
"""

from __future__ import annotations

import datetime as dt
import logging
import threading
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass

from calibration.camera_file import CameraIntrinsics, load_camera
from calibration.station import Station, load_station
from service.adapters.live import LiveSource
from service.adapters.mavlink_link import Uplink
from service.adapters.recorder import Recorder, RecordingReader, SessionPolicy
from service.adapters.source import FrameSource
from service.adapters.sources import open_source
from service.errors import ConfigError
from service.geometry.sun import SunDirection, sun_at, sun_direction
from service.runtime import Runtime, SunFeed, station_chain
from service.settings import Settings, default_station, source_kind
from service.sim.live import SimulatedCamera
from service.sim.scenario import make_scenario
from service.vision import kernels

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class StationParts:
    runtime: Runtime
    station: Station
    camera: CameraIntrinsics
    source_kind: str
    reader: RecordingReader | None


@dataclass(frozen=True, slots=True)
class CameraSetup:
    opener: Callable[[], FrameSource]
    camera: CameraIntrinsics
    station: Station
    wingspan_m: float
    pace_fps: float
    loop: bool
    kind: str
    sim_sun: SunDirection | None = None  # the simulated camera's own sun


def camera_setup(settings: Settings) -> CameraSetup:
    """The camera source, its intrinsics, the station and the wingspan the chain uses."""
    cs = settings.camera
    kind = source_kind(cs.source)
    wingspan = settings.chain.wingspan_m
    if kind == "sim":
        start = {} if cs.sim_start_range_m is None else {"start_range_m": cs.sim_start_range_m}
        sim = SimulatedCamera(make_scenario(cs.sim_scenario, seed=cs.sim_seed, **start))
        station = (
            sim.station if settings.station_file is None else load_station(settings.station_file)
        )
        if "wingspan_m" not in settings.chain.model_fields_set:
            wingspan = float(sim.scenario.wingspan_m)
        lt = sim.scenario.lighting  # lit through the renderer's own pose, not a station file's
        sun = sun_direction(sim.station.camera_pose, lt.sun_azimuth_deg, lt.sun_elevation_deg)
        return CameraSetup(lambda: sim, sim.intrinsics, station, wingspan, 0.0, True, kind, sun)
    if cs.camera_file is None:
        raise ConfigError(
            f"field 'camera.camera_file': required for camera.source {cs.source!r} "
            "(only 'sim' brings its own calibration)"
        )
    cam = load_camera(cs.camera_file)
    if settings.station_file is None:
        log.warning("no station_file: using the sample station; geodetic output is not surveyed")
        station = default_station()
    else:
        station = load_station(settings.station_file)
    fps = cs.fps if cs.fps > 0 else None
    pace = 0.0
    if kind in ("file", "folder") and cs.realtime:
        with open_source(cs.source, fps) as probe:
            pace = probe.nominal_fps or cs.fps or 30.0
            if probe.size_wh != cam.image_size_wh:
                raise ConfigError(
                    f"field 'camera.camera_file': calibrated for {cam.image_size_wh}, but "
                    f"{cs.source} delivers {probe.size_wh} frames"
                )
    loop = cs.loop and kind in ("file", "folder")

    def opener() -> FrameSource:
        return open_source(cs.source, fps)

    return CameraSetup(opener, cam, station, wingspan, pace, loop, kind)


def live_source(settings: Settings, setup: CameraSetup) -> LiveSource:
    cs = settings.camera
    return LiveSource(
        setup.opener,
        name=cs.source,  # LiveSource redacts credentials in URLs
        read_deadline_s=cs.read_deadline_s,
        retry_initial_s=cs.retry_initial_s,
        retry_max_s=cs.retry_max_s,
        hang_s=cs.hang_s,
        stale_after_s=cs.stale_after_s,
        pace_fps=setup.pace_fps,
        loop=setup.loop,
        # the simulated camera stamps each frame with its exposure instant on the same
        # monotonic clock; every other source is stamped on arrival
        inner_stamps=setup.kind == "sim",
    )


def sun_feed(settings: Settings, setup: CameraSetup) -> SunFeed:
    """Where the chain's sun comes from (settings `chain.sun`, see the module docstring)."""
    if settings.chain.sun == "off":
        return SunFeed("off", note="chain.sun is off")
    if setup.kind == "sim" and setup.sim_sun is not None:
        sim_sun = setup.sim_sun
        return SunFeed("simulator", lambda _t_unix_s: sim_sun)
    if settings.station_file is None:
        return SunFeed("unknown", note="no station_file: the site is not surveyed")
    pose = setup.station.camera_pose

    def at(t_unix_s: float) -> SunDirection:
        return sun_at(pose, dt.datetime.fromtimestamp(t_unix_s, dt.UTC))

    return SunFeed("clock", at)


@contextmanager
def open_station(settings: Settings, setup: CameraSetup | None = None) -> Iterator[StationParts]:
    """Open the parts; `setup` (from camera_setup) avoids building the camera twice."""
    if setup is None:
        setup = camera_setup(settings)
    chain = station_chain(
        setup.wingspan_m, setup.station, settings.chain.fin_arm_m, settings.chain.tip_chord_m,
        settings.chain.speed_range_mps, unmeasured_crab_deg=settings.chain.unmeasured_crab_deg,
    )  # fmt: skip
    # The chain's compiled kernels load in a thread of their own (~0.5-0.8 s once per
    # process; the first run on a machine compiles them, 20-30 s here): until they are in
    # place the chain runs on its OpenCV path, which gives the same values, so the station
    # serves from its first frame (as `track` does).
    kernels.defer()
    threading.Thread(target=kernels.load, name="kernels", daemon=True).start()
    with ExitStack() as stack:
        rs = settings.recorder
        recorder = None
        reader = None
        if rs.enabled:
            recorder = stack.enter_context(
                Recorder(rs.path, record_frames=rs.record_frames, segment_s=rs.segment_s)
            )
            reader = RecordingReader(rs.path)
        uplink = None
        if settings.mavlink.urls:
            uplink = stack.enter_context(Uplink(settings.mavlink, setup.station))
        runtime = Runtime(
            camera=setup.camera,
            station=setup.station,
            chain=chain,
            source=live_source(settings, setup),
            alert_limit_m=settings.chain.alert_limit_m,
            uplink=uplink,
            recorder=recorder,
            session_policy=SessionPolicy(rs.end_after_s) if rs.auto_session else None,
            history_s=settings.server.history_s,
            stop_at_end=False,
            sun=sun_feed(settings, setup),
        )
        try:
            yield StationParts(runtime, setup.station, setup.camera, setup.kind, reader)
        finally:
            runtime.stop()
