"""A live simulated camera: the simulator's renderer paced in real time (a FrameSource).

Used by `runway-tracker serve` when no camera is configured. It behaves like a camera: frames
come at the scenario's frame rate on the injected clock; if the consumer falls behind, the
frames it missed are dropped (counted in `dropped_frames`), never queued. The scenario loops
(approach again from the start). In real time, `t_capture_s` is the frame's scheduled
exposure instant on the clock (time.monotonic by default), not the end of its rendering;
otherwise the clock's reading at render. With `codec_quality` set,
each frame goes through a JPEG encode/decode round trip to imitate the camera's codec.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from types import TracebackType
from typing import Self

import cv2
import numpy as np

from calibration.camera_file import CameraIntrinsics
from calibration.station import Station
from service.errors import SourceError
from service.frame import Frame
from service.sim.render import FrameTruth, Renderer
from service.sim.scenario import Scenario, make_scenario


class SimulatedCamera:
    """FrameSource rendering `scenario` in real time.

    clock: seconds, monotonic (default time.monotonic). sleep: blocks for s seconds (default
    time.sleep). realtime=False delivers every frame at once with no pacing (tests, replay).
    loop=False ends the stream (read() -> None) after the last frame of the scenario.
    """

    def __init__(
        self,
        scenario: Scenario | None = None,
        *,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        realtime: bool = True,
        loop: bool = True,
        codec_quality: int | None = 90,
    ) -> None:
        self.scenario = scenario if scenario is not None else make_scenario("approach")
        self._renderer = Renderer(self.scenario)
        self._clock = clock
        self._sleep = sleep
        self._realtime = realtime
        self._loop = loop
        if codec_quality is not None and not 1 <= codec_quality <= 100:
            raise SourceError(f"codec_quality must be 1..100 or None, got {codec_quality}")
        self._quality = codec_quality
        self._t0: float | None = None
        self._next = 0  # next scheduled camera frame (counts across loops)
        self._seq = 0
        self._dropped = 0
        self._open = False
        self._last_truth: FrameTruth | None = None

    # -- FrameSource ------------------------------------------------------------------------
    @property
    def size_wh(self) -> tuple[int, int]:
        return self._renderer.cam.image_size_wh

    @property
    def nominal_fps(self) -> float:
        return float(self.scenario.fps)

    @property
    def corrupt_frames(self) -> int:
        return 0

    def read(self) -> Frame | None:
        if not self._open:
            raise SourceError("SimulatedCamera.read() outside its 'with' block")
        fps = self.scenario.fps
        n = self._renderer.n_frames
        if self._realtime:
            now = self._clock()
            if self._t0 is None:
                self._t0 = now
            due = math.floor((now - self._t0) * fps + 1e-9)
            if due > self._next:  # the consumer was late: those frames are gone
                self._dropped += due - self._next
                self._next = due
            wait = self._t0 + self._next / fps - now
            if wait > 0:
                self._sleep(wait)
        k = self._next
        if not self._loop and k >= n:
            return None
        img, truth = self._renderer.render(k % n)
        # The picture shows the scene at its scheduled exposure instant, so that is its capture
        # time; rendering (~30 ms) plays the part of sensor readout and transfer latency.
        t_capture = self._t0 + k / fps if self._realtime and self._t0 is not None else self._clock()
        if self._quality is not None:
            ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, self._quality])
            if not ok:
                raise SourceError("JPEG encoding of a simulated frame failed")
            img = np.asarray(cv2.imdecode(buf, cv2.IMREAD_COLOR), dtype=np.uint8)
        self._last_truth = truth
        frame = Frame(image=img, t_capture_s=t_capture, seq=self._seq)
        self._seq += 1
        self._next += 1
        return frame

    def __enter__(self) -> Self:
        _ = self._renderer.prep  # build the scene now, not inside the first read()
        self._open = True
        self._t0 = None
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self._open = False

    # -- extras for the station ---------------------------------------------------------------
    @property
    def intrinsics(self) -> CameraIntrinsics:
        """The simulated camera's calibration (what camera.yaml holds)."""
        return self._renderer.cam

    @property
    def station(self) -> Station:
        """The simulated site's surveyed camera pose and runway (what station.yaml holds)."""
        return self._renderer.station

    @property
    def dropped_frames(self) -> int:
        return self._dropped

    @property
    def last_truth(self) -> FrameTruth | None:
        """Exact truth of the frame last returned by read() (None before the first)."""
        return self._last_truth
