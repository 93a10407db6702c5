"""The station's one worker thread: frame -> step -> guidance -> uplink -> recorder -> snapshot.

The chain state lives here and only the worker writes it. Everybody else (the API on asyncio,
the dashboard, tests) reads immutable `Snapshot`s: the worker publishes each one through a
callback that the API turns into `loop.call_soon_threadsafe(...)`, so the event loop is woken
without sharing mutable state. Control requests (reset the background, start/stop a recording,
arm/disarm the uplink) are queued to the worker and answered through a Future, so they apply
between two frames, never in the middle of one.

Validity policy, in one place: the guidance handed to the uplink, the API and the recorder is
valid only when the chain says so, every number is finite, and the protection level is within
`chain.alert_limit_m`. The API additionally reports a track invalid once it is older than
`server.stale_after_s` (a stalled camera).

The sun (for the span model's sunlit near tip, ChainConfig.sun_cam): the core never reads the
clock, so the worker asks its SunFeed for the sun at the UTC wall clock (clock_unix) about
once a minute (the sun moves 0.25 deg/min) and hands the chain a config with the new
direction, between two frames.
"""

from __future__ import annotations

import collections
import concurrent.futures
import dataclasses
import json
import logging
import math
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from calibration.camera_file import CameraIntrinsics
from calibration.station import Station, camera_up
from service.adapters.recorder import Recorder, SessionPolicy, row_from
from service.adapters.source import FrameSource
from service.errors import SourceError
from service.frame import Frame
from service.geometry.sun import SunDirection
from service.guidance.compute import Guidance, guidance_from_track
from service.pipeline import (
    UNMEASURED_CRAB_DEG,
    ChainConfig,
    ChainState,
    initial_state,
    reset_background,
    step,
    with_speed_range,
)
from service.tracking.filter import ApproachFilter
from service.tracking.output import TrackOutput, TrackStatus

log = logging.getLogger(__name__)

COMMANDS = ("reset_background", "recording_start", "recording_stop", "uplink_arm", "uplink_disarm")
_TIMING_WINDOW = 300  # frames kept for the timing percentiles in /api/health


class UplinkPort(Protocol):
    """What the worker needs from the MAVLink adapter (service/adapters/mavlink_link.py)."""

    def on_output(self, guidance: Guidance | None, now_s: float) -> None: ...

    def arm(self) -> None: ...

    def disarm(self) -> None: ...

    def status(self) -> Any: ...


@dataclass(frozen=True, slots=True)
class SunFeed:
    """Where the chain's sun direction comes from (settings `chain.sun`).

    source: 'simulator' (the simulated camera's own lighting), 'clock' (the station's site
    and the UTC wall clock), 'off' (chain.sun is off) or 'unknown' (no surveyed site); at:
    the sun at a UTC time given as Unix seconds (None for 'off' / 'unknown'); refresh_s: how
    often the worker asks again; note: why the sun is off or unknown.
    """

    source: str
    at: Callable[[float], SunDirection] | None = None
    refresh_s: float = 60.0
    note: str | None = None


@dataclass(frozen=True, slots=True)
class FrameTiming:
    """One frame's cost through the worker, milliseconds.

    lag_ms: capture stamp -> worker picks the frame up; total_ms: capture -> snapshot
    published (what a websocket client sees, minus the event loop's share).
    """

    lag_ms: float
    step_ms: float
    guidance_ms: float
    uplink_ms: float
    record_ms: float
    total_ms: float


@dataclass(frozen=True, slots=True)
class Snapshot:
    """The newest state of the station, immutable (the worker builds a new one per frame).

    frame: the newest camera frame (for the video); out / guidance: the chain's output for it
    (None before the first frame). camera_stalled: no frame arrived within the read deadline.
    """

    version: int
    frame: Frame | None
    out: TrackOutput | None
    guidance: Guidance | None
    integrity_ok: bool
    camera_stalled: bool
    published_s: float
    timing: FrameTiming | None
    recording_session: int | None
    error: str | None = None


def station_chain(
    wingspan_m: float,
    station: Station,
    fin_arm_m: float | None,
    tip_chord_m: float,
    speed_range_mps: tuple[float, float] | None = None,
    *,
    unmeasured_crab_deg: float = UNMEASURED_CRAB_DEG,
) -> ChainConfig:
    """The station's chain configuration, in one place (the live station and `replay`).

    The filter's vertical (wing level, heading from the velocity) comes from the surveyed
    camera pose; fin arm, tip chord and the speed range are the aircraft's (settings
    `chain`; None: the monitor's generic flying speeds, `with_speed_range`), and without
    the fin arm the protection level allows for a crab up to unmeasured_crab_deg."""
    cfg = ChainConfig(
        wingspan_m=wingspan_m,
        tracker=ApproachFilter(up_cam=camera_up(station.camera_pose)),
        fin_arm_m=fin_arm_m,
        tip_chord_m=tip_chord_m,
        unmeasured_crab_rad=math.radians(unmeasured_crab_deg),
    )
    return cfg if speed_range_mps is None else with_speed_range(cfg, speed_range_mps)


def setup_json(station: Station, camera: CameraIntrinsics, chain: ChainConfig) -> str:
    """What a recorded session needs to be replayed through the same chain: station, camera
    intrinsics, wingspan, the aircraft model (fin arm, tip chord, flying speeds), the
    allowance for an unmeasured crab and the sun direction the chain had when the session
    started (the sun moves 0.25 deg a minute)."""
    return json.dumps(
        {
            "station": station.model_dump(mode="json"),
            "camera": {
                "camera_matrix": camera.camera_matrix.tolist(),
                "dist_coeffs": camera.dist_coeffs.tolist(),
                "image_size_wh": list(camera.image_size_wh),
            },
            "wingspan_m": chain.wingspan_m,
            "chain": {
                "fin_arm_m": chain.fin_arm_m,
                "tip_chord_m": chain.tip_chord_m,
                "sun_cam": None if chain.sun_cam is None else list(chain.sun_cam),
                "speed_range_mps": [chain.integrity.min_speed_mps, chain.integrity.max_speed_mps],
                "unmeasured_crab_deg": math.degrees(chain.unmeasured_crab_rad),
            },
        }
    )


def _percentiles(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"p50": None, "p99": None, "max": None}
    s = sorted(values)
    return {
        "p50": s[len(s) // 2],
        "p99": s[min(len(s) - 1, math.ceil(0.99 * len(s)) - 1)],
        "max": s[-1],
    }


class Runtime:
    """Owns the chain and runs it on one worker thread (see module docstring).

    source: entered and exited by the worker. uplink / recorder: already entered by the caller
    (or None). publish: called on the worker thread with each new Snapshot; it must not block
    (the API passes a function that calls loop.call_soon_threadsafe).
    """

    def __init__(
        self,
        *,
        camera: CameraIntrinsics,
        station: Station,
        chain: ChainConfig,
        source: FrameSource,
        alert_limit_m: float,
        uplink: UplinkPort | None = None,
        recorder: Recorder | None = None,
        session_policy: SessionPolicy | None = None,
        history_s: float = 180.0,
        clock: Callable[[], float] = time.monotonic,
        clock_unix: Callable[[], float] = time.time,
        stop_at_end: bool = True,
        sun: SunFeed | None = None,
    ) -> None:
        self.camera = camera
        self.station = station
        self.chain = chain
        self.source = source
        self.alert_limit_m = alert_limit_m
        self.uplink = uplink
        self.recorder = recorder
        self.policy = session_policy
        self.history_s = history_s
        self.clock = clock
        self.clock_unix = clock_unix
        self.stop_at_end = stop_at_end
        self.sun_feed = sun if sun is not None else SunFeed("off", note="no sun feed")
        self._sun: SunDirection | None = None
        self._sun_unix_s: float | None = None
        self._sun_error: str | None = None
        self._state: ChainState = initial_state(camera, chain)
        self._commands: queue.Queue[tuple[str, concurrent.futures.Future[dict[str, Any]]]] = (
            queue.Queue(maxsize=64)
        )
        self._subscribers: list[Callable[[Snapshot], None]] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._version = 0
        self._snapshot = Snapshot(0, None, None, None, False, False, clock(), None, None)
        self._history: collections.deque[tuple[float, Snapshot]] = collections.deque()
        self._timings: collections.deque[FrameTiming] = collections.deque(maxlen=_TIMING_WINDOW)
        self._frames = 0
        self._step_errors = 0
        self._ended = False
        self._last_error: str | None = None
        self.started_s = clock()
        self._refresh_sun()

    # -- lifecycle (called from the API's lifespan) -------------------------------------------
    def subscribe(self, publish: Callable[[Snapshot], None]) -> None:
        """Register a non-blocking callback for every new Snapshot (worker thread)."""
        self._subscribers.append(publish)

    def start(self) -> None:
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="station-worker", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 5.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                log.warning("station worker did not stop within %.1f s", timeout_s)
        self._thread = None

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    @property
    def ended(self) -> bool:
        return self._ended

    # -- readers (any thread) -----------------------------------------------------------------
    def snapshot(self) -> Snapshot:
        return self._snapshot

    def history(self, since_s: float | None = None) -> list[Snapshot]:
        with self._lock:
            items = list(self._history)
        return [s for t, s in items if since_s is None or t > since_s]

    def timing_stats(self) -> dict[str, Any]:
        with self._lock:
            ts = list(self._timings)
        return {
            "frames": self._frames,
            "step_errors": self._step_errors,
            "window_frames": len(ts),
            **{
                name: _percentiles([getattr(t, name) for t in ts])
                for name in (f.name for f in dataclasses.fields(FrameTiming))
            },
        }

    def request(self, command: str) -> concurrent.futures.Future[dict[str, Any]]:
        """Queue a control command for the worker; the Future gets its result dict."""
        if command not in COMMANDS:
            raise ValueError(f"unknown command {command!r}, expected one of {COMMANDS}")
        fut: concurrent.futures.Future[dict[str, Any]] = concurrent.futures.Future()
        if not self.running:
            fut.set_exception(RuntimeError("station worker is not running"))
            return fut
        try:
            self._commands.put_nowait((command, fut))
        except queue.Full:
            fut.set_exception(RuntimeError("too many pending control requests"))
        return fut

    # -- the worker -----------------------------------------------------------------------
    def _run(self) -> None:
        try:
            with self.source:
                while not self._stop.is_set():
                    self._do_commands()
                    try:
                        frame = self.source.read()
                    except SourceError as exc:
                        self._on_no_frame(str(exc))
                        continue
                    if frame is None:
                        self._ended = True
                        self._on_no_frame("source ended")
                        if self.stop_at_end:
                            break
                        self._stop.wait(0.1)
                        continue
                    self._process(frame)
        except Exception as exc:  # the worker must report, not vanish
            log.exception("station worker failed")
            self._last_error = f"worker failed: {exc}"
            self._publish_state(self._snapshot.frame, None, None, stalled=True)
        finally:
            self._ended = True
            self._close_session()
            self._fail_pending()

    def _fail_pending(self) -> None:
        while True:
            try:
                _, fut = self._commands.get_nowait()
            except queue.Empty:
                return
            fut.set_exception(RuntimeError("station worker stopped"))

    def _do_commands(self) -> None:
        while True:
            try:
                cmd, fut = self._commands.get_nowait()
            except queue.Empty:
                return
            try:
                result = self._command(cmd)
                # Readers see the effect at once, not only from the next frame.
                self._snapshot = dataclasses.replace(
                    self._snapshot,
                    recording_session=None if self.recorder is None else self.recorder.session_id,
                )
                fut.set_result(result)
            except Exception as exc:
                fut.set_exception(exc)

    def _command(self, cmd: str) -> dict[str, Any]:
        if cmd == "reset_background":
            self._state = reset_background(self._state)
            return {"background": "reset"}
        if cmd == "recording_start":
            if self.recorder is None:
                raise RuntimeError("the recorder is disabled in this configuration")
            sid = self.recorder.start_session(
                "manual", "operator", setup_json(self.station, self.camera, self.chain)
            )
            if self.policy is not None:
                self.policy.manual = True
            return {"session_id": sid, "recording": True}
        if cmd == "recording_stop":
            closed = None if self.recorder is None else self.recorder.session_id
            self._close_session()
            return {"session_id": closed, "recording": False}
        if self.uplink is None:
            raise RuntimeError("no MAVLink uplink is configured (mavlink.urls is empty)")
        if cmd == "uplink_arm":
            self.uplink.arm()
            return {"armed": True}
        self.uplink.disarm()
        return {"armed": False}

    def _close_session(self) -> None:
        if self.recorder is not None and self.recorder.session_id is not None:
            self.recorder.stop_session()
        if self.policy is not None:
            self.policy.manual = False

    def _on_no_frame(self, why: str) -> None:
        self._last_error = why
        if self.uplink is not None:
            self.uplink.on_output(None, self.clock())
        self._publish_state(self._snapshot.frame, self._snapshot.out, None, stalled=True)

    def _validity(
        self, guidance: Guidance | None, out: TrackOutput
    ) -> tuple[Guidance | None, bool]:
        pl = out.protection_level_m
        integrity_ok = pl is not None and math.isfinite(pl) and pl <= self.alert_limit_m
        if guidance is not None and guidance.valid and not integrity_ok:
            guidance = dataclasses.replace(guidance, valid=False)
        return guidance, integrity_ok

    def _refresh_sun(self) -> None:
        """Ask the sun feed again when refresh_s of wall clock have passed (either way: a
        clock stepped back is a new time too) and give the chain the new direction."""
        feed = self.sun_feed
        if feed.at is None:
            return
        now = self.clock_unix()
        if self._sun_unix_s is not None and abs(now - self._sun_unix_s) < feed.refresh_s:
            return
        self._sun_unix_s = now
        sun: SunDirection | None = None
        try:
            sun = feed.at(now)
            chain = dataclasses.replace(self.chain, sun_cam=None if sun is None else sun.sun_cam)
            self._sun_error = None
        except Exception as exc:  # a failing feed is an unknown sun, never a dead station
            log.warning("sun direction failed: %s", exc)
            self._sun_error = f"sun direction failed: {exc}"
            sun, chain = None, dataclasses.replace(self.chain, sun_cam=None)
        self._sun = sun
        if chain.sun_cam != self.chain.sun_cam:
            self.chain = chain
            self._state = dataclasses.replace(self._state, cfg=chain)

    def sun_status(self) -> dict[str, Any]:
        """What the chain knows of the sun, for /api/health (any thread)."""
        sun, t = self._sun, self._sun_unix_s
        return {
            "source": self.sun_feed.source,
            "known": sun is not None,
            "above_horizon": self.chain.sun_cam is not None,
            "azimuth_deg": None if sun is None else sun.azimuth_deg,
            "elevation_deg": None if sun is None else sun.elevation_deg,
            "updated_unix_s": t if sun is not None else None,
            "note": self._sun_error or self.sun_feed.note,
        }

    def _process(self, frame: Frame) -> None:
        self._refresh_sun()
        t0 = self.clock()
        try:
            self._state, out = step(self._state, frame)
        except Exception as exc:  # a failing chain is an invalid output, never a dead station
            self._step_errors += 1
            if self._step_errors <= 5 or self._step_errors % 100 == 0:
                log.exception(
                    "chain step failed on frame %d (%d so far)", frame.seq, self._step_errors
                )
            self._last_error = f"chain step failed: {exc}"
            self._state = initial_state(self.camera, self.chain)
            out = TrackOutput(frame.seq, frame.t_capture_s, False, TrackStatus.LOST)
        t1 = self.clock()
        guidance: Guidance | None
        try:
            guidance = guidance_from_track(out, self.station)
        except Exception as exc:
            log.warning("guidance failed on frame %d: %s", frame.seq, exc)
            guidance = None
        guidance, integrity_ok = self._validity(guidance, out)
        t2 = self.clock()
        if self.uplink is not None:
            try:
                self.uplink.on_output(guidance, self.clock())
            except Exception:
                log.exception("uplink failed on frame %d", frame.seq)
        t3 = self.clock()
        self._record(frame, out, guidance)
        t4 = self.clock()
        self._frames += 1
        self._publish_state(frame, out, guidance, stalled=False, integrity_ok=integrity_ok)
        t5 = self.clock()
        timing = FrameTiming(
            lag_ms=1e3 * (t0 - frame.t_capture_s),
            step_ms=1e3 * (t1 - t0),
            guidance_ms=1e3 * (t2 - t1),
            uplink_ms=1e3 * (t3 - t2),
            record_ms=1e3 * (t4 - t3),
            total_ms=1e3 * (t5 - frame.t_capture_s),
        )
        with self._lock:
            self._timings.append(timing)
        self._snapshot = dataclasses.replace(self._snapshot, timing=timing)

    def _record(self, frame: Frame, out: TrackOutput, guidance: Guidance | None) -> None:
        rec = self.recorder
        if rec is None:
            return
        try:
            if self.policy is not None:
                action = self.policy.decide(
                    out.pos_cam_m is not None, out.t_s, rec.session_id is not None
                )
                if action == "start":
                    rec.start_session(
                        "approach",
                        "auto: track acquired",
                        setup_json(self.station, self.camera, self.chain),
                    )
                elif action == "stop":
                    rec.stop_session()
            if rec.session_id is not None:
                rec.record(row_from(out, guidance, self.clock_unix()))
                if rec.record_frames:
                    rec.record_frame(frame, self.source.nominal_fps or 30.0)
        except Exception as exc:
            log.exception("recorder failed on frame %d", frame.seq)
            self._last_error = f"recorder failed: {exc}"

    def _publish_state(
        self,
        frame: Frame | None,
        out: TrackOutput | None,
        guidance: Guidance | None,
        *,
        stalled: bool,
        integrity_ok: bool = False,
    ) -> None:
        now = self.clock()
        self._version += 1
        snap = Snapshot(
            version=self._version,
            frame=frame,
            out=out,
            guidance=guidance if not stalled else None,
            integrity_ok=integrity_ok,
            camera_stalled=stalled,
            published_s=now,
            timing=self._snapshot.timing,
            recording_session=None if self.recorder is None else self.recorder.session_id,
            error=self._last_error if stalled else None,
        )
        self._snapshot = snap
        if not stalled:
            with self._lock:
                self._history.append((now, snap))
                while self._history and now - self._history[0][0] > self.history_s:
                    self._history.popleft()
        for publish in self._subscribers:
            try:
                publish(snap)
            except Exception:
                log.exception("snapshot subscriber failed")

    def health(self) -> dict[str, Any]:
        """Camera, pipeline and link state for /api/health (any thread)."""
        src_health: Any = None
        health_fn = getattr(self.source, "health", None)
        if callable(health_fn):
            src_health = health_fn()
        snap = self._snapshot
        return {
            "source": src_health,
            "pipeline": self.timing_stats(),
            "worker_running": self.running,
            "source_ended": self._ended,
            "last_error": self._last_error,
            "uplink": None if self.uplink is None else self.uplink.status(),
            "recording_session": snap.recording_session,
            "uptime_s": self.clock() - self.started_s,
            "sun": self.sun_status(),
        }
