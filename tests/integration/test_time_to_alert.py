"""Time-to-alert: over >= 1000 injected losses of the target the output turns invalid within
100 ms (issue 4).

What runs: the station's per-frame path after vision, for real: the frozen-frame guard on
the image, paper B's geometry (service.geometry.wingspan_range.fix_from_measurement) on the
measured tips, the ApproachFilter track stage, the integrity monitor on every output, and
the staleness check the runtime applies on its own clock when no frame arrives. Vision is
replaced by its contract: it returns the two tips (projected truth plus pixel noise) when
the aircraft is seen and nothing when it is not (the full chain on rendered video is
measured by bench/bench_tracking.py).

Loss kinds, each injected from a confirmed track of a 3 deg approach:
- occlusion: the aircraft is hidden (no measurement);
- half-occlusion: one wing is hidden, the span halves (a fix at twice the range);
- black: the camera delivers black frames (no measurement);
- frozen: the camera repeats its last image with new timestamps;
- gone: no frame arrives at all.
Every loss restarts from a snapshot of the healthy run (all states are immutable).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from calibration.camera_file import CameraIntrinsics
from service.geometry.wingspan_range import fix_from_measurement, project_wing_tips
from service.tracking import integrity
from service.tracking.filter import ApproachFilter
from service.tracking.output import CameraFix, TrackOutput, TrackStatus, WingspanMeasurement
from service.tracking.tracker import TrackState

FPS = 30.0
W, H = 1280, 720
F_PX = 3630.0
WINGSPAN_M = 8.5
CAM = CameraIntrinsics(
    np.array([[F_PX, 0.0, W / 2], [0.0, F_PX, H / 2], [0.0, 0.0, 1.0]]), np.zeros(5), (W, H)
)
ICFG = integrity.IntegrityConfig()
FILTER = ApproachFilter()
TTA_S = 0.1
LOSS_FRAMES = 6  # each loss lasts longer than the allowed delay
KINDS = ("occlusion", "half-occlusion", "black", "frozen", "gone")
TIP_SIGMA_PX = 0.3


def _pos(t_s: float) -> npt.NDArray[np.float64]:
    """Camera-frame position: from 1500 m closing at 30 m/s on a 3 deg path, 12 m right."""
    z = 1500.0 - 30.0 * t_s
    return np.array([12.0 + 1.5 * math.sin(0.4 * t_s), -0.05 * z, z])


def _image(i: int, kind: str) -> npt.NDArray[np.uint8]:
    """A small stand-in image with fresh sensor noise each frame (black: all zero)."""
    if kind == "black":
        return np.zeros((48, 64), np.uint8)
    rng = np.random.default_rng([21, i])
    return np.clip(rng.normal(180.0, 2.0, (48, 64)), 0, 255).astype(np.uint8)


def _fix(i: int, kind: str, rng: np.random.Generator) -> CameraFix | None:
    """What vision + geometry deliver for frame i under the given condition."""
    if kind in ("occlusion", "black"):
        return None
    t = i / FPS
    tips = project_wing_tips(CAM, _pos(t), WINGSPAN_M) + rng.normal(0.0, TIP_SIGMA_PX, (2, 2))
    if kind == "half-occlusion":
        tips[1] = 0.5 * (tips[0] + tips[1])
    sigma_span = math.sqrt(2.0) * TIP_SIGMA_PX
    meas = WingspanMeasurement(tips, float(np.linalg.norm(tips[1] - tips[0])), sigma_span, 0.8)
    return fix_from_measurement(CAM, meas, WINGSPAN_M, t)


@dataclass(frozen=True)
class Station:
    """Guard -> geometry -> track stage -> integrity, as the station's worker runs them."""

    track: TrackState | None = None
    guard: integrity.FrameGuard = field(default_factory=integrity.FrameGuard)
    last: TrackOutput | None = None

    def feed(
        self, i: int, image: npt.NDArray[np.uint8], fix: CameraFix | None
    ) -> tuple[Station, TrackOutput]:
        t = i / FPS
        guard, frozen = integrity.check_frame(self.guard, image)
        if frozen:
            out = integrity.frozen_output(self.last, i, t)
            return Station(self.track, guard, out), out
        track = FILTER.advance(self.track, fix, t)
        out = TrackOutput(i, t, False, TrackStatus.SEARCHING, fix=fix)
        if track is not None:
            out = TrackOutput(
                i, t, track.status == TrackStatus.CONFIRMED, track.status,
                pos_cam_m=track.x[:3].copy(), vel_cam_mps=track.x[3:].copy(),
                cov_cam_m2=track.p[:3, :3].copy(), fix=fix,
            )  # fmt: skip
        out = integrity.apply(out, track, ICFG)
        return Station(track, guard, out), out


def _healthy(n: int) -> tuple[list[Station], list[npt.NDArray[np.uint8]]]:
    rng = np.random.default_rng(11)
    st = Station()
    states, images = [], []
    for i in range(n):
        img = _image(i, "normal")
        st, _ = st.feed(i, img, _fix(i, "normal", rng))
        states.append(st)
        images.append(img)
    return states, images


def _delay_gone(st: Station) -> float:
    """The runtime polls its clock every 5 ms and publishes invalid once the last output is
    stale; delay from the last frame."""
    assert st.last is not None
    for j in range(1, 400):
        now = st.last.t_s + 0.005 * j
        if integrity.stale(st.last, now, ICFG):
            return now - st.last.t_s
    return math.inf


def _delay(
    st: Station, k: int, kind: str, image_k: npt.NDArray[np.uint8], rng: np.random.Generator
) -> float:
    """Inject LOSS_FRAMES lost frames after frame k; delay from the first lost frame's time
    to the first invalid output. Once invalid, it must stay invalid for the whole loss."""
    if kind == "gone":
        return _delay_gone(st)
    t_loss = (k + 1) / FPS
    delay = math.inf
    for j in range(LOSS_FRAMES):
        i = k + 1 + j
        image = image_k if kind == "frozen" else _image(i, kind)
        st, out = st.feed(i, image, None if kind == "frozen" else _fix(i, kind, rng))
        if not out.valid and delay == math.inf:
            delay = out.t_s - t_loss
        if delay < math.inf:
            assert not out.valid, f"{kind}: valid again during the loss at frame {i}"
    return delay


def test_every_injected_loss_turns_the_output_invalid_within_100_ms() -> None:
    n = 300
    states, images = _healthy(n)
    good = [k for k, s in enumerate(states) if s.last is not None and s.last.valid]
    assert len(good) >= n - 10, "the healthy run must be valid almost throughout"
    rng = np.random.default_rng(12)
    worst = dict.fromkeys(KINDS, 0.0)
    count = dict.fromkeys(KINDS, 0)
    for m, k in enumerate((good * 4)[:1100]):
        kind = KINDS[m % len(KINDS)]
        worst[kind] = max(worst[kind], _delay(states[k], k, kind, images[k], rng))
        count[kind] += 1
    assert sum(count.values()) >= 1000
    assert min(count.values()) >= 200
    assert max(worst.values()) <= TTA_S, worst


def test_the_track_comes_back_after_a_short_occlusion() -> None:
    """The monitor is not simply stuck at invalid: after the loss the output recovers."""
    rng = np.random.default_rng(13)
    st = Station()
    valid = []
    for i in range(200):
        kind = "occlusion" if 100 <= i < 110 else "normal"
        st, out = st.feed(i, _image(i, kind), _fix(i, kind, rng))
        valid.append(out.valid)
    assert not any(valid[100:110])
    assert all(valid[120:])
