"""Integrity monitor: when the track may be believed (issue 4).

From the filter's covariance each output gets 1-sigma accuracies (horizontal, vertical,
range) and a protection level

    PL = k * sqrt(lambda_max(P_pos)) + R * b    (k = 5.33: ~1e-7 for a Gaussian 3-D axis)

where b (`range_bias_frac`) bounds a relative range error that is not Gaussian and that no
covariance shows: a wing tip run a pixel or two onto a cloud's texture for seconds makes
every fix of those seconds long by the same amount (in the GBAS manner, a bias bound added
to the Gaussian term, not folded into sigma: the reported 1-sigma stays what it is).

The output is valid only while ALL of these hold:
- the track is confirmed (coasting, tentative and lost are invalid at once: a loss of the
  target turns the output invalid on the first frame without a gated fix);
- the last gated fix is no older than `max_fix_age_s`;
- PL <= alert limit AL = alert_limit_m + alert_limit_range_frac * range;
- the track is not confidently slower than min_speed_mps or faster than max_speed_mps;
- (on in the chain) the track's range rate is known: its 1-sigma is within
  max_range_rate_sigma_mps. The
  span measures the range rate (the bearings measure the rest of the velocity well); a
  young track's range rate comes from its own few fixes, so fixes that are wrong in a
  smooth way (a span latched onto a ghost of the aircraft in the background and growing by
  a pixel a frame) make a flight of their own; once it has settled, such fixes no longer
  fit it and are rejected;
- (with `flight_evidence`, on in the chain) positive evidence of flight: tracked for at
  least `min_flight_evidence_s`, and speed - flight_evidence_k * sigma >= min_speed_mps,
  sigma the velocity's 1-sigma along its own direction. The velocity state carries range
  rate and bearing rate together, so an aircraft flying straight at the camera (small
  bearing rate, clear range rate) passes; a still cloud feature whose fixes agree with
  each other does not;
- the filter is consistent: its running normalised innovation squared stays below
  `max_nis_avg` (3 is nominal for 3 measured components);
- every number is finite and the monitor itself ran: any exception inside it, or a
  missing / unexpected track object, makes the output invalid (reason "monitor-failure").

`check_frame` catches a frozen source (the same image again, whatever its timestamp): the
frame must then not reach the chain and the output is `frozen_output` (invalid).
`stale` covers the case the pipeline cannot see (the source stops delivering frames): the
runtime calls it with the wall-clock time and the last output's capture time.

Camera frame (x right, y down, z forward); a level camera's vertical is y, horizontal x-z.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace

import cv2
import numpy as np
import numpy.typing as npt

from service.tracking.kalman import FloatArray
from service.tracking.output import TrackOutput, TrackStatus
from service.tracking.tracker import PROTECTION_K, TrackState

log = logging.getLogger(__name__)


# The chain's max_range_rate_sigma_mps (service.pipeline.ChainConfig, bench_tracking).
RANGE_RATE_SIGMA_MPS = 10.0


@dataclass(frozen=True, slots=True)
class IntegrityConfig:
    """Alert limit AL = alert_limit_m + alert_limit_range_frac * range (metres);
    protection_k: PL multiplier of the largest 1-sigma axis; max_fix_age_s: oldest gated fix
    a valid output may rest on (100 ms = 3 frames at 30 fps); max_nis_avg: consistency
    limit of the running NIS; max_frame_gap_s: frames older than this are stale;
    bearing_floor_rad: 1-sigma direction error that does not average out over frames (mast
    shake, residual distortion; e.g. 0.15 px / focal length), added across the line of sight
    to the reported covariance; range_floor_frac: relative 1-sigma range error that does not
    average out (a systematic span error over the span: the chain sets it from the predicted
    span each frame), added along the line of sight; range_bias_frac: the relative range
    error bound added (times the range) to the protection level and not to the covariance
    (the chain sets it from the predicted span each frame: ChainConfig.pl_span_bias_px over
    the span); min_speed_mps / max_speed_mps: an
    aircraft on approach or
    climb-out moves at flying speed: a confirmed track of a still object (a tree top, a
    cloud feature) or of something impossibly fast is not the aircraft; min_flight_evidence_s
    / flight_evidence_k: the time window and the sigma multiple of the evidence of flight
    (until a track shows it is flying at >= min_speed_mps it is not valid); flight_evidence:
    whether that rule applies (the chain, service.pipeline.ChainConfig, turns it on; off by
    default here only because a bare filter fed from 1500 m cannot show it within the first
    frames, see the report on issue 4); max_range_rate_sigma_mps: the largest 1-sigma of the
    range rate (the velocity along the line of sight) a valid track may have: a third of
    an approach speed (bench_tracking's scenarios: valid rows whose velocity sigma was
    4-10 m/s had 1-6 % mean range error, below 2 m/s 0.2-1 %; the departure's one wild
    valid row of session 3, 22 % short on a latched span, had 20 m/s). Off (infinite) by
    default here for the reason flight_evidence is: a bare filter fed from 1500 m takes
    1.5 s to know its range rate to 10 m/s (span noise 0.4 px); the chain sets
    RANGE_RATE_SIGMA_MPS."""

    alert_limit_m: float = 10.0
    alert_limit_range_frac: float = 0.1
    protection_k: float = PROTECTION_K
    max_fix_age_s: float = 0.07
    max_nis_avg: float = 12.0
    max_frame_gap_s: float = 0.08
    bearing_floor_rad: float = 0.0
    range_floor_frac: float = 0.0
    range_bias_frac: float = 0.0
    min_speed_mps: float = 8.0
    max_speed_mps: float = 120.0
    flight_evidence: bool = False
    min_flight_evidence_s: float = 0.2
    flight_evidence_k: float = 1.0
    max_range_rate_sigma_mps: float = math.inf


@dataclass(frozen=True, slots=True)
class IntegrityReport:
    """sigma_*_m: 1-sigma accuracies; protection_level_m, alert_limit_m; valid; reason:
    "ok" or why not (first failing rule)."""

    sigma_horizontal_m: float
    sigma_vertical_m: float
    sigma_range_m: float
    protection_level_m: float
    alert_limit_m: float
    valid: bool
    reason: str


def accuracies(pos_cam_m: FloatArray, cov_cam_m2: FloatArray) -> tuple[float, float, float]:
    """(sigma_horizontal_m, sigma_vertical_m, sigma_range_m) from the (3, 3) covariance.

    Horizontal: sqrt(var_x + var_z) (2-D RMS); vertical: sqrt(var_y); range: sqrt(u' P u).
    """
    p = np.asarray(pos_cam_m, dtype=np.float64)
    c = np.asarray(cov_cam_m2, dtype=np.float64)
    u = p / float(np.linalg.norm(p))
    sh = math.sqrt(max(float(c[0, 0] + c[2, 2]), 0.0))
    sv = math.sqrt(max(float(c[1, 1]), 0.0))
    sr = math.sqrt(max(float(u @ c @ u), 0.0))
    return sh, sv, sr


def reported_cov(
    pos_cam_m: FloatArray,
    cov_cam_m2: FloatArray,
    bearing_floor_rad: float,
    range_floor_frac: float = 0.0,
) -> FloatArray:
    """(3, 3) position covariance as reported: the filter's plus (R sigma_b)^2 across the
    line of sight (a direction error the filter cannot average away) and (R f_r)^2 along it
    (a relative range error that does not average away: a span measured short by the same
    fraction of a pixel frame after frame)."""
    p = np.asarray(pos_cam_m, dtype=np.float64)
    r = float(np.linalg.norm(p))
    c = np.asarray(cov_cam_m2, dtype=np.float64)
    if not (r > 0.0 and (bearing_floor_rad > 0.0 or range_floor_frac > 0.0)):
        return c.copy()
    u = p / r
    uu = np.outer(u, u)
    across = (r * max(bearing_floor_rad, 0.0)) ** 2 * (np.eye(3) - uu)
    along = (r * max(range_floor_frac, 0.0)) ** 2 * uu
    return np.asarray(c + across + along)


def assess(track: TrackState | None, t_s: float, cfg: IntegrityConfig) -> IntegrityReport:
    """The integrity verdict for the track at time t_s (never raises)."""
    nan = math.nan
    try:
        return _assess(track, t_s, cfg)
    except Exception:  # a failure of the monitor must never let a position through
        log.exception("integrity monitor failed")
        return IntegrityReport(nan, nan, nan, nan, nan, False, "monitor-failure")


def _assess(track: TrackState | None, t_s: float, cfg: IntegrityConfig) -> IntegrityReport:
    nan = math.nan
    if track is None:
        return IntegrityReport(nan, nan, nan, nan, nan, False, "no-track")
    pos = track.x[:3]
    if not (np.all(np.isfinite(track.x)) and np.all(np.isfinite(track.p)) and pos[2] > 0):
        return IntegrityReport(nan, nan, nan, nan, nan, False, "non-finite")
    cov = reported_cov(pos, track.p[:3, :3], cfg.bearing_floor_rad, cfg.range_floor_frac)
    sh, sv, sr = accuracies(pos, cov)
    lam = float(np.linalg.eigvalsh(0.5 * (cov + cov.T)).max())
    rng = float(np.linalg.norm(pos))
    pl = cfg.protection_k * math.sqrt(max(lam, 0.0)) + rng * max(cfg.range_bias_frac, 0.0)
    al = cfg.alert_limit_m + cfg.alert_limit_range_frac * rng
    reason = "ok"
    nis_avg = getattr(track, "nis_avg", None)
    if track.status != TrackStatus.CONFIRMED:
        reason = f"status-{track.status}"
    elif not (t_s - track.last_fix_t_s <= cfg.max_fix_age_s):
        reason = "fix-too-old"
    elif not (math.isfinite(pl) and pl <= al):
        reason = "protection-level-exceeds-alert-limit"
    elif not _plausible_speed(track, cfg):
        reason = "implausible-speed"
    elif cfg.flight_evidence and not _flying(track, t_s, cfg):
        reason = "no-evidence-of-flight"
    elif not _range_rate_sigma_mps(track) <= cfg.max_range_rate_sigma_mps:
        reason = "range-rate-unknown"
    elif nis_avg is not None and not float(nis_avg) <= cfg.max_nis_avg:
        reason = "filter-inconsistent"
    elif not all(math.isfinite(v) for v in (sh, sv, sr)):
        reason = "non-finite"
    return IntegrityReport(sh, sv, sr, pl, al, reason == "ok", reason)


def _flying(track: TrackState, t_s: float, cfg: IntegrityConfig) -> bool:
    """Positive evidence of flight: tracked for >= min_flight_evidence_s (a track without a
    start time has none) and speed - k * sigma_along >= min_speed_mps, sigma_along the
    velocity's 1-sigma along its own direction. The velocity is the camera-frame rate of
    the position, range rate and bearing rate together."""
    started = getattr(track, "started_t_s", None)
    if started is None or not t_s - float(started) >= cfg.min_flight_evidence_s:
        return False
    v = np.asarray(track.x[3:], dtype=np.float64)
    speed = float(np.linalg.norm(v))
    if not (math.isfinite(speed) and speed > 0.0):
        return False
    u = v / speed
    sig = math.sqrt(max(float(u @ track.p[3:, 3:] @ u), 0.0))
    return speed - cfg.flight_evidence_k * sig >= cfg.min_speed_mps


def _range_rate_sigma_mps(track: TrackState) -> float:
    """1-sigma of the velocity along the line of sight (m/s)."""
    u = np.asarray(track.x[:3], dtype=np.float64)
    u = u / float(np.linalg.norm(u))
    return math.sqrt(max(float(u @ track.p[3:, 3:] @ u), 0.0))


def _velocity_sigma_mps(track: TrackState) -> float:
    """The velocity's largest 1-sigma axis (m/s)."""
    return math.sqrt(max(float(np.linalg.eigvalsh(track.p[3:, 3:]).max()), 0.0))


def _plausible_speed(track: TrackState, cfg: IntegrityConfig) -> bool:
    """False only when the speed is confidently outside [min, max] (3 sigma of the velocity
    covariance's largest axis), so a young track with an unknown velocity is not rejected."""
    speed = float(np.linalg.norm(track.x[3:]))
    sig = _velocity_sigma_mps(track)
    return speed + 3.0 * sig >= cfg.min_speed_mps and speed - 3.0 * sig <= cfg.max_speed_mps


def apply(out: TrackOutput, track: TrackState | None, cfg: IntegrityConfig) -> TrackOutput:
    """The chain's output with valid, protection_level_m and (the reported) cov_cam_m2 set
    by the monitor."""
    try:
        rep = assess(track, out.t_s, cfg)
        pl = rep.protection_level_m if math.isfinite(rep.protection_level_m) else None
        cov = out.cov_cam_m2
        if cov is not None and out.pos_cam_m is not None:
            cov = reported_cov(out.pos_cam_m, cov, cfg.bearing_floor_rad, cfg.range_floor_frac)
        return replace(out, valid=bool(out.pos_cam_m is not None and rep.valid),
                       protection_level_m=pl, cov_cam_m2=cov)  # fmt: skip
    except Exception:
        log.exception("integrity monitor failed")
        return replace(out, valid=False)


def stale(last: TrackOutput | None, now_s: float, cfg: IntegrityConfig) -> bool:
    """True when the last output is too old to stand behind (the source stopped): the
    runtime must then publish invalid guidance. now_s and last.t_s on the same clock."""
    if last is None:
        return True
    age = now_s - last.t_s
    return not (math.isfinite(age) and age <= cfg.max_frame_gap_s)


@dataclass(frozen=True, slots=True)
class FrameGuard:
    """Frozen-source detection: the signature of the last image and how many repeats of it
    followed. A live sensor never delivers two identical images (its noise differs every
    frame), so an exact repeat means a frozen camera or encoder."""

    signature: bytes | None = None
    repeats: int = 0


# Rows and columns between the pixels of the signature subsample.
SIGNATURE_STRIDE = 3


def frame_signature(image: npt.NDArray[np.uint8]) -> bytes:
    """The image's shape and its strided subsample itself (every 3rd row and column of the
    top-left 3 * floor(H / 3) x 3 * floor(W / 3) pixels), as bytes.

    Compared exactly, not hashed: copying ~1/9 of the image costs ~0.1 ms at 720p, a digest
    of it several times that. A nearest-neighbour resize by exactly 1/3 picks rows and
    columns 0, 3, 6, ... in one vectorised pass (numpy's strided gather is ~8x slower).
    """
    s = SIGNATURE_STRIDE
    h, w = image.shape[:2]
    head = bytes(str(image.shape), "ascii")
    if h < s or w < s:
        return head + np.ascontiguousarray(image).tobytes()
    crop = image[: h - h % s, : w - w % s]
    sub = cv2.resize(
        crop, (crop.shape[1] // s, crop.shape[0] // s), interpolation=cv2.INTER_NEAREST
    )
    return head + np.asarray(sub).tobytes()


def check_frame(
    guard: FrameGuard, image: npt.NDArray[np.uint8], signature: bytes | None = None
) -> tuple[FrameGuard, bool]:
    """(new guard, frozen?) for the next image. Pure: the guard is replaced, not changed.
    signature: frame_signature(image) when the caller has it (Frame.signature)."""
    sig = frame_signature(image) if signature is None else signature
    if guard.signature is not None and sig == guard.signature:
        return FrameGuard(sig, guard.repeats + 1), True
    return FrameGuard(sig, 0), False


def frozen_output(out_prev: TrackOutput | None, seq: int, t_s: float) -> TrackOutput:
    """The invalid output for a frozen frame: the last position kept for display, marked
    coasting and invalid."""
    if out_prev is None:
        return TrackOutput(seq, t_s, False, TrackStatus.SEARCHING)
    status = TrackStatus.SEARCHING if out_prev.pos_cam_m is None else TrackStatus.COASTING
    return replace(out_prev, seq=seq, t_s=t_s, valid=False, status=status, measurement=None,
                   fix=None)  # fmt: skip
