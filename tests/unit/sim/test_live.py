"""SimulatedCamera: pacing on an injected clock, dropped frames, looping, the FrameSource API."""

from __future__ import annotations

import numpy as np
import pytest

from service.adapters.source import FrameSource
from service.errors import SourceError
from service.sim.live import SimulatedCamera
from service.sim.scenario import Scenario, make_scenario


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0
        self.sleeps: list[float] = []

    def __call__(self) -> float:
        return self.now

    def sleep(self, s: float) -> None:
        self.sleeps.append(s)
        self.now += s


@pytest.fixture(scope="module")
def small_scenario() -> Scenario:
    # a short, small-frame run keeps the renderer set-up fast
    return make_scenario(
        "approach",
        seed=5,
        width_px=320,
        height_px=180,
        hfov_deg=20.0,
        start_range_m=400.0,
        end_range_m=300.0,
        fps=10.0,
    )


def test_paces_frames_at_the_scenario_rate(small_scenario: Scenario) -> None:
    clk = FakeClock()
    cam = SimulatedCamera(small_scenario, clock=clk, sleep=clk.sleep, codec_quality=None)
    src: FrameSource = cam
    with src:
        frames = [src.read() for _ in range(4)]
    assert [f.seq for f in frames if f is not None] == [0, 1, 2, 3]
    times = [f.t_capture_s for f in frames if f is not None]
    assert np.allclose(np.diff(times), 0.1)
    assert clk.sleeps == pytest.approx([0.1, 0.1, 0.1])
    assert src.size_wh == (320, 180)
    assert src.nominal_fps == 10.0
    assert frames[0] is not None and frames[0].image.shape == (180, 320, 3)


def test_late_consumer_drops_frames_not_queues(small_scenario: Scenario) -> None:
    clk = FakeClock()
    cam = SimulatedCamera(small_scenario, clock=clk, sleep=clk.sleep, codec_quality=None)
    with cam:
        cam.read()
        clk.now += 0.55  # consumer busy for 5.5 frame periods
        cam.read()
        truth = cam.last_truth
    assert cam.dropped_frames == 4
    assert truth is not None and truth.frame == 5


def test_loops_and_matches_renderer_truth(small_scenario: Scenario) -> None:
    cam = SimulatedCamera(small_scenario, realtime=False, codec_quality=80)
    n = small_scenario.n_frames
    with cam:
        for _ in range(n + 1):
            f = cam.read()
    assert f is not None and f.seq == n
    assert cam.last_truth is not None and cam.last_truth.frame == 0
    assert cam.intrinsics.image_size_wh == (320, 180)
    assert cam.station.runway.heading_deg == small_scenario.runway_heading_deg


def test_finite_stream_ends(small_scenario: Scenario) -> None:
    cam = SimulatedCamera(small_scenario, realtime=False, loop=False, codec_quality=None)
    with cam:
        frames = [cam.read() for _ in range(small_scenario.n_frames + 2)]
    assert frames[-1] is None and frames[-2] is None
    assert frames[-3] is not None


def test_read_outside_with_block_is_an_error(small_scenario: Scenario) -> None:
    cam = SimulatedCamera(small_scenario, realtime=False)
    with pytest.raises(SourceError, match="with"):
        cam.read()


def test_bad_codec_quality(small_scenario: Scenario) -> None:
    with pytest.raises(SourceError, match="codec_quality"):
        SimulatedCamera(small_scenario, codec_quality=0)


def test_capture_time_is_the_scheduled_exposure_not_the_render_end(
    small_scenario: Scenario,
) -> None:
    clk = FakeClock()
    cam = SimulatedCamera(small_scenario, clock=clk, sleep=clk.sleep, codec_quality=None)
    with cam:
        first = cam.read()
        clk.now += 0.55  # consumer late: frame 5 is due, its exposure was at t0 + 0.5 s
        late = cam.read()
    assert first is not None and late is not None
    assert late.t_capture_s - first.t_capture_s == pytest.approx(0.5)
    assert late.t_capture_s < clk.now
