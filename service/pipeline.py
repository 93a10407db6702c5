"""The core chain as one explicit state and one step function (paper B, sections 2.1-2.2).

    state = initial_state(cam, cfg)
    for frame in source:
        state, out = step(state, frame)

`step` is pure: it never opens files or reads the clock (the frame carries its timestamp),
and it never modifies the state it is given (the background array is replaced, not written).
Stages: background -> difference -> noise-derived threshold -> mask -> target selection ->
sub-pixel wing tips -> pinhole range and position -> track stage (replaceable, see
service/tracking/tracker.py).

Speed: once tracking, only a gated window around the prediction is converted to grey and
differenced, and the mask, its components and the background's edge map are taken only in
the box the predicted aircraft can occupy (plus the reach of the filters); every
confirmed_full_every-th frame searches the whole frame. Without a track, search_every > 1
(off by default) searches only every search_every-th frame. The full-frame background is
refreshed every `bg_update_every` frames (with the equivalent blending weight); its edge map
is computed whole only when a whole-frame search needs it. So the per-frame cost while
tracking hardly grows with the image size (bench/bench_core.py prints it).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt

from calibration.camera_file import CameraIntrinsics
from service.frame import Frame
from service.geometry.pinhole import project_points
from service.geometry.wingspan_range import fix_from_measurement
from service.tracking.bearing_hold import (
    bearing_fix,
    bearing_measurement,
    bearing_nis,
    is_bearing_fix,
    is_bearing_measurement,
)
from service.tracking.filter import ApproachFilter
from service.tracking.heading import (
    FIN_MIN_SPAN_PX,
    TIP_FAR_SEEN,
    TIP_NEAR_SHADED,
    TIP_NEAR_SUN_SLOPE,
    UP_CAM,
    ImageYaw,
    near_tip_sun_cos,
    seen_chord_fraction,
    yaw_from_fin,
)
from service.tracking.integrity import (
    RANGE_RATE_SIGMA_MPS,
    FrameGuard,
    IntegrityConfig,
    check_frame,
    frozen_output,
)
from service.tracking.integrity import apply as apply_integrity
from service.tracking.output import (
    REFUSED_OFF_CENTRE,
    CameraFix,
    TrackOutput,
    TrackStatus,
    WingspanMeasurement,
)
from service.tracking.tracker import TrackStage, TrackState
from service.vision.aircraft_region import aircraft_region, keep_region
from service.vision.background import (
    GAIN_RATIO_RANGE,
    BackgroundModel,
    BoxXYXY,
    edge_in,
    gain_ratio,
    gradient_magnitude,
    init_background,
    to_gray,
    update_background,
    with_edge,
    with_gain,
    with_local_edge,
)
from service.vision.far_blob import fuselage_blob
from service.vision.foreground import (
    ForegroundMask,
    difference,
    foreground_mask,
    robust_noise_sigma,
)
from service.vision.line_tips import fuselage_centre, measure_line_tips
from service.vision.sky_objects import init_background_objects
from service.vision.small_stats import line_fit, median_small
from service.vision.target import (
    Candidate,
    Expectation,
    best_candidate,
    fuselage_peak,
    score_candidate,
)
from service.vision.wingtips import measure_wingtips

# keep_fill="aircraft" keeps only the aircraft's shape from this span (pixels) up.
REGION_MIN_SPAN_PX = 28.0
# Refined span vs the blob's binary span: beyond this ratio the refinement ran off the wing.
MAX_SPAN_REFINE_RATIO = 1.4
# Far-range line measurement: the crude axis is used only for a blob this elongated, and a
# span this far (relative) from the guess is measured again with the new span as the guess.
LINE_AXIS_MIN_ASPECT = 3.0
LINE_REGUESS = 0.15
# Gate of a bearing-only fix on the prediction (chi-square, 2 dof, 99 %; the filter's own
# gate is 3 dof, 99.9 %).
BEARING_GATE_CHI2 = 9.21
# A track whose range grows faster than this flies away (_receding), m/s.
RECEDING_MPS = 2.0
# Most fixes kept for the evidence of motion (3 s at 30 fps).
MAX_MOTION_FIXES = 90
# Largest |time| (s) or |coordinate| (m) of a fix the scatter of the fixes is taken from.
MAX_FIX_ABS = 1e9
# Largest relative range error (or bearing error, rad) a floor is built from: far beyond
# any alert limit, so a larger one changes no verdict, and its square stays finite.
MAX_REL_ERROR = 10.0


# Without the aircraft model the protection level allows for a crab up to this (ChainConfig.
# unmeasured_crab_rad; the settings' chain.unmeasured_crab_deg and `track
# --unmeasured-crab-deg` set it, at most MAX_UNMEASURED_CRAB_DEG).
UNMEASURED_CRAB_DEG = 15.0
MAX_UNMEASURED_CRAB_DEG = 45.0


@dataclass(frozen=True, slots=True)
class ChainConfig:
    """Tuning of the chain. wingspan_m is the only required field.

    bg_alpha_per_s: background blending rate (fraction of the new frame per second of video);
    bg_update_every: frames between full-frame background refreshes; init_median_px: window
    of the spatial first background; k_sigma / k_sigma_high: low / high thresholds in units
    of the difference noise; min_threshold: floor of the low threshold (grey levels);
    shake_px: camera shake allowed for at background edges (pixels); highpass_px: box size
    of the high-pass that removes broad cloud residuals from the mask;
    min_pixels: smallest component; link_px: gap joined between pieces of one aircraft;
    min_range_m / max_range_m: plausible ranges (bound the span in pixels while searching);
    gate_scale / gate_margin_px: gated search window half size = scale * predicted span +
    margin; keep_margin_px: margin of the frozen background box around the target;
    min_quality: measurements below are not used as fixes; min_aspect: smallest span /
    thickness of a blob measured as a wing line; tip_iterations: refinement passes per tip;
    span_noise_floor_px: added in
    quadrature to the span sigma (shake and what the contrast-dependent tip term of
    service.vision.wingtips leaves; residual scatter ~0.35-0.5 px at high tip contrast on
    rendered mp4v video);
    reinit_after_s: without a confirmed track for this long, the background is re-initialised;
    init_objects: (re-)initialise with service.vision.sky_objects.init_background_objects
    (erases an aircraft of any size, also in front of clouds); keep_fill: how the
    target's box is filled at each background update ("coons" or "freeze", see
    update_background; "aircraft": from REGION_MIN_SPAN_PX only the aircraft's shape in it
    keeps the old background, see service.vision.aircraft_region);
    tracker_gate_hits: fixes a track needs before the search is confined to its gate (until
    then every tentative_full_every-th frame searches the whole frame, and afterwards every
    confirmed_full_every-th; 0 = never); search_every: without a track, only every
    search_every-th frame (by frame count) is searched whole (1 = every frame; the others
    only keep the background current: at 30 fps, 3 is a search at 10 Hz, and acquisition
    waits at most search_every - 1 frames; off by default, see step); consistency_fixes /
    consistency_window_s / max_range_scatter: a confirmed track is valid only while the
    robust scatter and median of the relative range residuals of its last consistency_fixes
    fixes, and of no fix older than consistency_window_s, stay below max_range_scatter (at least
    min(consistency_fixes // 2, consistency_min_fixes) of them, so a slow frame rate does
    not make the test unreachable); offset_window_s / offset_min_fixes /
    max_offset_drift_per_s / max_offset_scatter_px: valid also needs the fuselage's offset
    between the tips to hold still (`_steady_tips`: drift below max_offset_drift_per_s,
    fraction of the span per second, and RMS scatter about it below max_offset_scatter_px,
    over offset_min_fixes offsets of the last offset_window_s); max_offset_jump_px /
    max_offset_jump_frac / offset_jump_min_span_px: from offset_jump_min_span_px measured
    span, a span whose fuselage offset lies farther from the median of those recent offsets
    than max_offset_jump_px and max_offset_jump_frac of the span is not measured
    (`_offset_jumped`; inf = off); gap_min_s / max_gap_jump_frac: while the recent fixes
    (motion_window_s) hold the largest gap of more than gap_min_s (a coast) and enough fixes
    before it, valid also needs the fixes after it to lie within max_gap_jump_frac of the
    range of the straight line in time of those before it (`_jumped_across_gap`; inf =
    off). It lapses once the fixes before the gap age out of the window (~2 s after a 1 s
    coast);
    gain_step_frac: a frame brighter or darker than the background by more than this
    fraction (median ratio over a sparse grid, service.vision.background.gain_ratio) is a
    step of the camera's gain (auto exposure; a cloud over the sun on fixed exposure): the
    background, the aircraft's held region with it, is scaled by the ratio before the
    difference (`_follow_gain`; 0 = off). Without it a 15-30 % step made every pixel of
    textured sky a candidate and the held region a ghost, and the track was lost for 1-2 s
    (the simulator's "exposure" scenario, docs/core.md session 14);
    tracker: the track stage (ApproachFilter: EKF, heading compensation, track management);
    integrity: the monitor's alert limit and rules (valid only within them);
    bearing_floor_px: direction error that does not average out (mast shake), added across
    the line of sight to the reported covariance; edge_margin_px: a tip this close to the
    image border is no wingspan measurement (the wing may continue outside); fin_arm_m:
    distance from the wing tips back to the top of the fin, which enables the image yaw
    (crab) measurement (None = off); tip_chord_m: the aircraft's wing chord at the tips (0 =
    not modelled: paper B's cos psi), tip_chord_seen / tip_chord_seen_sigma: the fraction of
    it that the measured span holds beyond the mid-chord tips when the aircraft is yawed, and
    its 1-sigma (the span model of service.tracking.heading: the leading-edge corner of one
    tip shows 0.5-0.75 of its half chord, the trailing-edge corner of the other between
    nothing and 0.9, with the lighting; 0.6 was measured on the simulator's 10 and 20 deg
    crabs, whose near tip is shaded, 0.1-0.4 on its small negative yaws, whose near tip is
    sunlit, see docs/core.md); tip_corner_blur_px: the span model's corner fade w, pixels
    (a corner much smaller is faded out; empirical: the area method shows sub-pixel corners
    in full, the fade stands in for the sunlit near tip and a chain span shortfall at
    450-600 m, see service.tracking.heading);
    sun_cam: vector towards the sun in the camera frame (None = not known): while the track
    tells which wing tip is the near one and the sun lights that tip's side face, the seen
    fraction is lowered from tip_chord_seen (the shaded near tip's) to
    heading.seen_chord_fraction's, c_seen / c = (tip_far_seen + tip_near_shaded -
    tip_near_sun_slope max(cos, 0)) / 2 with 1-sigma tip_chord_lit_sigma and no corner fade
    (fitted on the simulator's white aircraft under a clear sky, see
    bench/bench_tip_chord.py and docs/core.md; the station computes the sun from its place
    and the UTC clock, settings chain.sun, and `track` from --station with --sun-az-el or
    --start-utc, service.geometry.sun);
    line_span_px: below this span (the mask's, while searching) the wing is measured as a
    thin line through the fuselage (service.vision.line_tips) instead of from the mask's end
    points, and the line floor below applies; line_track_span_px: the same while tracking,
    for the predicted span (40 px: at 28-40 px the line's span error against truth on the
    seed-1 approach had an RMS of 0.65-1.25 px on H.264 8 Mbit/s and 1.1-3.4 px on mp4v, the
    mask's 1.8-7.4 and 1.6-7.7 px: the far blob joins cloud residue);
    line_at_prediction: while tracking below line_track_span_px, when no candidate near the
    prediction was measured (none in the gate, the best one off the prediction by more than
    half the span plus the slack, or its tips not found), the line is measured through the
    fuselage found near the prediction (`_measure_line_at`; off by default: over seeds 1-4
    it kept far tracks measured but was not better within 800 m, see docs/core.md);
    span_floor_px /
    line_span_floor_px: 1-sigma span error that does not average out over frames, of the mask
    and of the line method (measured on rendered mp4v approaches: median span errors of
    -0.5 to +0.9 px at 300-800 m, -1.4 to +0.6 px at 1-2.5 km, mostly mp4v's quantisation of
    the faint outer wing, see bench/bench_far_span.py; 0.7 px puts the truth inside
    the reported 2 sigma in 95 % (range) / 92 % (3-D) of the valid frames of the seed-1
    approach, 0.3 px in 59 %, 0.8 px in 100 %): span_floor_px is now only the floor while a
    track has too few fixes to measure its own scatter, line_span_floor_px the lower bound of
    the line method's (the far range stays as unsure as measured); min_span_floor_px /
    scatter_floor_k / residual_median_k / bearing_scatter_k: the reported range 1-sigma is
    at least scatter_floor_k times the robust scatter of the track's own recent fixes about
    their straight line in time and residual_median_k times the track's offset from their
    median, and never below min_span_floor_px over the span (the mask method) or
    line_span_floor_px (the line method); the reported bearing 1-sigma likewise at least
    bearing_scatter_k times their direction scatter and never below bearing_floor_px
    (`_range_floor_frac`, `_bearing_floor_rad`; scatter_floor_k 0.7 chosen by a sweep over the
    seed 1-4 approaches and the seed-1 six scenarios on both codecs, bench/bench_validity.py
    and docs/core.md: pooled 2-sigma range coverage 0.96 / 0.99 (mp4v / H.264 8 Mbit/s
    approaches), 0.93 / 0.96 (six scenarios), against 1.00 everywhere with the fixed floors);
    pl_span_bias_px: a span error in pixels that no covariance shows, added as a bias bound
    (over the predicted span, times the range) to the protection level and not to the
    reported sigma (`_range_bias_frac`, service.tracking.integrity): a tip run onto a
    cloud's texture makes the fixes of seconds long by 1-2.5 px together (10 deg renders,
    approach seed 3 at 1.25 km, span 49 px: the tips long for 2.5 s, the track 3.5 % short,
    5.5 sigma, above the Gaussian protection level on 11 valid rows). 1.0 px: no valid row
    above it on the seed 1-4 approaches at 10 and 20 deg and the seed-1 six scenarios, both
    codecs, at a cost of 8-9 % of the approaches' valid rows at 20 deg (~2 % of the six
    scenarios'; docs/core.md, session 14). 1.5 px (session 17): held-out seed 9 (mp4v) had 5
    valid rows at 1.0-1.11 x the 1 px bound, a new track at 490 m on spans 3.6 px short;
    1.5 px is the smallest step of 0.25 px with none over it on seeds 1-9 and 17-20 (fresh)
    and the seed-1 six scenarios, both codecs (worst 0.95 x), at a cost of 2.5-6.5 % of the
    valid rows;
    motion_window_s / motion_min_fixes / motion_min_span_s / motion_k: the evidence of motion
    (`_moving`): a straight-line fit over the fixes of the last motion_window_s (at least
    motion_min_fixes of them spanning motion_min_span_s) must show a speed motion_k sigma
    above the monitor's min_speed_mps; min_fuselage_ratio: a measurement is an aircraft only
    if the contrast summed across the wing peaks between the tips by this factor over the
    wing's (service.vision.target.fuselage_peak; measured 3-14 on rendered aircraft within
    2.5 km, median 1.6 on the cloud features the chain had measured); max_fuselage_offset:
    and the peak lies within this fraction of the span of the tips' midpoint (measured
    <= 0.074 in a 20 deg crab; a larger crab needs a larger value);
    max_fuselage_offset_level / level_crab_rad: from FIN_MIN_SPAN_PX of span, while neither
    this frame's fin yaw nor the track's image crab reaches level_crab_rad (always without
    the fin cue, fin_arm_m None), the fuselage must lie within max_fuselage_offset_level
    instead (_fuselage_offset_limit); unmeasured_crab_rad: without the fin cue (fin_arm_m
    None) the crab is neither measured nor corrected, and the protection level carries the
    range error a crab this large leaves, 1 / cos - 1 of the range (_range_bias_frac;
    session 16: a 20 deg crab from 300 m left valid rows 4.6 % long, 1.9 x their PL);
    bearing_hold_span_px / bearing_hold_s / bearing_min_snr / bearing_sigma_px: while
    tracking below bearing_hold_span_px predicted span (0 = off), a frame whose span is not
    measured gives a bearing-only fix on the fuselage blob found near the prediction
    (service.vision.far_blob, at least bearing_min_snr times the noise, compact; 1-sigma
    bearing_sigma_px), for at most bearing_hold_s after the track's last span fix: the
    track follows the far aircraft and keeps its box protected in the background, its range
    from the process model (service.tracking.bearing_hold; never evidence for `valid`).
    """

    wingspan_m: float
    bg_alpha_per_s: float = 2.0
    bg_update_every: int = 4
    init_median_px: int = 31
    k_sigma: float = 3.5
    k_sigma_high: float = 6.0
    min_threshold: float = 3.0
    shake_px: float = 0.5
    highpass_px: int = 31
    min_pixels: int = 3
    link_px: int = 5
    min_range_m: float = 15.0
    max_range_m: float = 6000.0
    gate_scale: float = 0.65
    gate_margin_px: float = 16.0
    keep_margin_px: int = 6
    keep_fill: str = "aircraft"
    span_ratio: float = 1.35
    span_slack_px: float = 3.0
    max_search_span_frac: float = 0.5
    min_quality: float = 0.05
    span_noise_floor_px: float = 0.5
    min_aspect: float = 0.0
    tip_iterations: int = 3
    reinit_after_s: float = 1.5
    init_objects: bool = True
    tracker_gate_hits: int = 5
    search_every: int = 1
    tentative_full_every: int = 4
    confirmed_full_every: int = 15
    consistency_fixes: int = 15
    consistency_window_s: float = 2.5
    consistency_min_fixes: int = 7
    max_range_scatter: float = 0.03
    offset_window_s: float = 1.0
    offset_min_fixes: int = 8
    max_offset_drift_per_s: float = 0.04
    max_offset_scatter_px: float = 2.0
    max_offset_jump_px: float = 1.5
    max_offset_jump_frac: float = 0.01
    offset_jump_min_span_px: float = 60.0
    gap_min_s: float = 0.3
    max_gap_jump_frac: float = 0.03
    gain_step_frac: float = 0.03
    tracker: TrackStage = field(default_factory=ApproachFilter)
    # The chain requires positive evidence of flight: a still cloud feature whose fixes
    # agree with each other is never valid (issue 4); and a known range rate: a young track
    # on smoothly wrong fixes (a span latched onto a ghost) is not.
    integrity: IntegrityConfig = field(
        default_factory=lambda: IntegrityConfig(
            flight_evidence=True, max_range_rate_sigma_mps=RANGE_RATE_SIGMA_MPS
        )
    )
    bearing_floor_px: float = 0.15
    edge_margin_px: float = 3.0
    fin_arm_m: float | None = None
    tip_chord_m: float = 0.0
    tip_chord_seen: float = 0.6
    tip_chord_seen_sigma: float = 0.2
    tip_corner_blur_px: float = 0.5
    sun_cam: tuple[float, float, float] | None = None
    tip_far_seen: float = TIP_FAR_SEEN
    tip_near_shaded: float = TIP_NEAR_SHADED
    tip_near_sun_slope: float = TIP_NEAR_SUN_SLOPE
    tip_chord_lit_sigma: float = 0.12
    line_span_px: float = 28.0
    line_track_span_px: float = 40.0
    line_at_prediction: bool = False
    span_floor_px: float = 0.7
    line_span_floor_px: float = 1.2
    min_span_floor_px: float = 0.15
    pl_span_bias_px: float = 1.5
    scatter_floor_k: float = 0.7
    bearing_scatter_k: float = 0.6
    residual_median_k: float = 1.0
    motion_window_s: float = 3.0
    motion_min_fixes: int = 5
    motion_min_span_s: float = 0.5
    motion_k: float = 2.0
    min_fuselage_ratio: float = 2.5
    max_fuselage_offset: float = 0.1
    max_fuselage_offset_level: float = 0.05
    level_crab_rad: float = math.radians(15.0)
    unmeasured_crab_rad: float = math.radians(UNMEASURED_CRAB_DEG)
    bearing_hold_span_px: float = 28.0
    bearing_hold_s: float = 3.0
    bearing_min_snr: float = 6.0
    bearing_sigma_px: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.wingspan_m) and self.wingspan_m > 0):
            raise ValueError(f"wingspan_m must be a positive number, got {self.wingspan_m}")
        if not (math.isfinite(self.tip_chord_m) and 0.0 <= self.tip_chord_m < self.wingspan_m):
            raise ValueError(f"tip_chord_m must be in [0, wingspan_m), got {self.tip_chord_m}")
        if not (math.isfinite(self.tip_corner_blur_px) and self.tip_corner_blur_px >= 0.0):
            raise ValueError(f"tip_corner_blur_px must be >= 0, got {self.tip_corner_blur_px}")
        unit = ("tip_chord_seen", "tip_chord_seen_sigma", "tip_chord_lit_sigma",
                "max_fuselage_offset", "max_fuselage_offset_level", "level_crab_rad",
                "unmeasured_crab_rad")  # fmt: skip
        for name in unit:
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 <= v <= 1.0):
                raise ValueError(f"{name} must be in [0, 1], got {v}")
        for name in ("gain_step_frac", "gap_min_s", "max_gap_jump_frac"):
            v = getattr(self, name)
            if not v >= 0.0:  # NaN too: a NaN would turn the rule off without a word
                raise ValueError(f"{name} must be >= 0 (inf = off), got {v}")
        for name in ("min_span_floor_px", "scatter_floor_k", "bearing_scatter_k",
                     "residual_median_k", "pl_span_bias_px"):  # fmt: skip
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 <= v <= 100.0):
                raise ValueError(f"{name} must be in [0, 100], got {v}")
        for name in ("tip_far_seen", "tip_near_shaded", "tip_near_sun_slope"):
            v = getattr(self, name)
            if not (math.isfinite(v) and -2.0 <= v <= 2.0):
                raise ValueError(f"{name} must be in [-2, 2], got {v}")
        if self.sun_cam is not None:
            sun = np.asarray(self.sun_cam, dtype=np.float64)
            if not (sun.shape == (3,) and np.all(np.isfinite(sun)) and np.linalg.norm(sun) > 0):
                raise ValueError(f"sun_cam must be a non-zero 3-vector, got {self.sun_cam}")

    @property
    def tip_chord_seen_m(self) -> float:
        """c_seen of the span model: the part of the tip chord the measured span holds."""
        return self.tip_chord_seen * self.tip_chord_m


@dataclass(frozen=True, slots=True)
class ChainState:
    """Everything that changes over time: the background model and the track.

    bg: None until the first frame; track: None while searching; last_t_s: timestamp of the
    previous frame (None before the first); keep_box: the target's box frozen in the
    background; frames: frames stepped so far; unconfirmed_since_s: since when there has
    been no confirmed track (None while there is one); range_residuals: the last fixes'
    relative range residuals against the track, (t_s, residual) (the consistency test of
    `valid`); guard:
    the frozen-frame detector; last_out: the previous output (repeated, invalid, for a
    frozen frame); recent_fixes: the track's fixes (t_s, x_m, y_m, z_m) of the last
    motion_window_s (the evidence of motion); tip_offsets: the fuselage's offset between the
    tips, (t_s, fraction of the span, span_px), of the last offset_window_s (`_steady_tips`).
    """

    cam: CameraIntrinsics
    cfg: ChainConfig
    bg: BackgroundModel | None = None
    track: TrackState | None = None
    last_t_s: float | None = None
    keep_box: BoxXYXY | None = None
    frames: int = 0
    unconfirmed_since_s: float | None = None
    range_residuals: tuple[tuple[float, float], ...] = ()
    guard: FrameGuard = field(default_factory=FrameGuard)
    last_out: TrackOutput | None = None
    recent_fixes: tuple[tuple[float, float, float, float], ...] = ()
    tip_offsets: tuple[tuple[float, float, float], ...] = ()


def with_speed_range(cfg: ChainConfig, speed_range_mps: tuple[float, float]) -> ChainConfig:
    """cfg whose monitor takes (min, max) m/s as the aircraft's flying speeds: a track
    confidently outside them, or without evidence of flying faster than min, is not valid
    (service.tracking.integrity, and the chain's evidence of motion)."""
    lo, hi = speed_range_mps
    integrity = replace(cfg.integrity, min_speed_mps=lo, max_speed_mps=hi)
    return replace(cfg, integrity=integrity)


def initial_state(cam: CameraIntrinsics, cfg: ChainConfig) -> ChainState:
    """A chain that has seen nothing: no background, no track."""
    return ChainState(cam, cfg)


def reset_background(state: ChainState) -> ChainState:
    """Forget the background (it is rebuilt from the next frame); the track is kept."""
    return replace(state, bg=None, keep_box=None, unconfirmed_since_s=None)


def _grow(box: BoxXYXY, margin: int, size_wh: tuple[int, int]) -> BoxXYXY:
    x0, y0, x1, y1 = box
    w, h = size_wh
    return (max(0, x0 - margin), max(0, y0 - margin), min(w, x1 + margin), min(h, y1 + margin))


def _track_box(
    state: ChainState, track: TrackState | None, size_wh: tuple[int, int]
) -> BoxXYXY | None:
    """Background box protected for the tracked aircraft: ~1.3 span wide, ~0.9 span tall.

    Built from the track (its filtered position and the span that range implies), never
    from this frame's mask, so cloud residuals merged into a blob cannot make it grow.
    """
    if track is None or not track.x[2] > 1.0:
        return None
    uv = project_points(state.cam, track.x[:3].reshape(1, 3))[0]
    span = state.cam.fx * state.cfg.wingspan_m / float(np.linalg.norm(track.x[:3]))
    span = min(span, state.cfg.max_search_span_frac * size_wh[0])
    m = state.cfg.keep_margin_px + 0.15 * span
    half_w, half_h = 0.5 * span + m, 0.3 * span + m
    box = (
        math.floor(uv[0] - half_w),
        math.floor(uv[1] - half_h),
        math.ceil(uv[0] + half_w) + 1,
        math.ceil(uv[1] + half_h) + 1,
    )
    x0, y0, x1, y1 = _grow(box, 0, size_wh)
    return None if x1 - x0 < 3 or y1 - y0 < 3 else (x0, y0, x1, y1)


def _track_region(
    state: ChainState, track: TrackState, keep: BoxXYXY, meas: WingspanMeasurement | None
) -> npt.NDArray[np.bool_] | None:
    """Where the tracked aircraft can be inside its keep box (keep_fill="aircraft"): its
    shape around the track's position and span, along this frame's measured wing line (or
    level without a measurement). None below REGION_MIN_SPAN_PX: a small target keeps its
    whole box (Coons fill), as the far-range chain was tuned with."""
    uv = project_points(state.cam, track.x[:3].reshape(1, 3))[0]
    span = state.cam.fx * state.cfg.wingspan_m / float(np.linalg.norm(track.x[:3]))
    if span < REGION_MIN_SPAN_PX:
        return None
    axis = np.array([1.0, 0.0])
    if meas is not None:
        e = meas.tips_uv[1] - meas.tips_uv[0]
        n = float(np.hypot(e[0], e[1]))
        if n > 1.0:
            axis = e / n
    return aircraft_region(keep, uv, axis, span)


def _expectation(
    state: ChainState, track: TrackState, t_s: float, size_wh: tuple[int, int]
) -> tuple[Expectation, BoxXYXY] | None:
    """Predicted centre, span and the gated window, or None if the prediction is unusable."""
    pred = state.cfg.tracker.predict(track, t_s)
    pos = pred.pos_cam_m
    if not pos[2] > 1.0:
        return None
    uv = project_points(state.cam, pos.reshape(1, 3))[0]
    range_m = float(np.linalg.norm(pos))
    span_px = math.sqrt(state.cam.fx * state.cam.fy) * state.cfg.wingspan_m / range_m
    # Position uncertainty in pixels widens the window when coasting: the whole position
    # sigma at the range, but at most the covariance carried into the image (pinhole
    # Jacobian) plus one predicted span. The range's own variance, which dominates far away,
    # hardly moves the image point: counted in full it made the window nearly the whole
    # frame at 1.3-1.9 km (every gated frame as costly as a search). Nearer, where the whole
    # sigma is below a span, the window is as before (measured: the image covariance alone,
    # a few pixels there, lost the track in coasting spells that the wider window bridges).
    sig_px = math.sqrt(float(np.trace(pred.cov_cam_m2))) * state.cam.fx / range_m
    sig_px = min(sig_px, _image_sigma_px(state.cam, pos, pred.cov_cam_m2) + span_px)
    slack = 4.0 + 3.0 * min(sig_px, 200.0)
    half = state.cfg.gate_scale * span_px + state.cfg.gate_margin_px + slack
    w, h = size_wh
    x0, y0 = int(max(0, uv[0] - half)), int(max(0, uv[1] - half))
    x1, y1 = int(min(w, uv[0] + half + 1)), int(min(h, uv[1] + half + 1))
    if x1 - x0 < 8 or y1 - y0 < 8:
        return None
    # The span changes by a percent or so per frame; allow for the crude (mask) span's noise.
    ratio = state.cfg.span_ratio + state.cfg.span_slack_px / max(span_px, 1.0)
    return Expectation(uv, span_px, half, slack, ratio), (x0, y0, x1, y1)


def _image_sigma_px(
    cam: CameraIntrinsics, pos_cam_m: npt.NDArray[np.float64], cov_cam_m2: npt.NDArray[np.float64]
) -> float:
    """sqrt(trace(J P J^T)) in pixels: the position covariance P (3, 3) carried into the image
    by the pinhole Jacobian J (2, 3) of (u, v) = (fx x / z, fy y / z) at pos_cam_m (3,)."""
    x, y, z = (float(v) for v in pos_cam_m)
    jac = np.array([[cam.fx / z, 0.0, -cam.fx * x / z**2], [0.0, cam.fy / z, -cam.fy * y / z**2]])
    return math.sqrt(max(float(np.trace(jac @ cov_cam_m2 @ jac.T)), 0.0))


def _span_bounds(state: ChainState, width_px: int) -> tuple[float, float]:
    f_b = math.sqrt(state.cam.fx * state.cam.fy) * state.cfg.wingspan_m
    hi = min(f_b / state.cfg.min_range_m, state.cfg.max_search_span_frac * width_px)
    return f_b / state.cfg.max_range_m, hi


def _near_box(expect: Expectation, window: BoxXYXY) -> BoxXYXY | None:
    """The box (frame pixels, within window) the predicted aircraft can occupy: the mask is
    taken only there.

    Cloud residuals that touch the aircraft would otherwise merge with it into one component
    and drag its end points away.
    """
    ox, oy, wx1, wy1 = window
    u, v = float(expect.centre_uv[0]) - ox, float(expect.centre_uv[1]) - oy
    half_w = 0.65 * expect.span_px + expect.slack_px
    half_h = 0.45 * expect.span_px + expect.slack_px
    x0, x1 = max(0, int(u - half_w)), min(wx1 - ox, int(u + half_w) + 2)
    y0, y1 = max(0, int(v - half_h)), min(wy1 - oy, int(v + half_h) + 2)
    if x1 <= x0 or y1 <= y0:
        return None
    return x0 + ox, y0 + oy, x1 + ox, y1 + oy


def _filter_box(near: BoxXYXY, window: BoxXYXY, cfg: ChainConfig) -> BoxXYXY:
    """_near_box grown by the reach of the mask's filters, within window: where _foreground
    computes the mask (and reads the background's edge map) while tracking."""
    ox, oy, wx1, wy1 = window
    sub = _grow(near, (max(cfg.highpass_px, 1) | 1) // 2 + 2, (wx1, wy1))
    return max(sub[0], ox), max(sub[1], oy), sub[2], sub[3]


# The local edge map of a track's background is taken this much larger than the frame's
# filter box, so the boxes of the frames until the next refresh still lie inside it.
LOCAL_EDGE_MARGIN_PX = 8


def _foreground(  # noqa: PLR0917 - one call site, arguments in stage order
    bg: BackgroundModel,
    diff: np.ndarray,
    window: BoxXYXY,
    sigma: float,
    cfg: ChainConfig,
    expect: Expectation | None,
) -> ForegroundMask:
    """The foreground mask of the window (diff: its (h, w) difference image).

    Tracking (expect): the mask only inside _near_box. It is computed over that box grown by
    the reach of its filters (the high-pass box and the 3x3 closing; within the window) and
    cut to the box grown by half the link square: the same mask values and the same
    components as over the whole window with everything outside the box cleared, for a
    fraction of the pixels. The edge map is taken only where it is needed (edge_in).
    """
    ox, oy, wx1, wy1 = window
    if expect is None:
        sub, near = window, None
    else:
        near = _near_box(expect, window)
        if near is None:
            return ForegroundMask(diff[:1, :1], np.zeros((1, 1), np.uint8), 0.0, (ox, oy))
        sub = _filter_box(near, window, cfg)
    a0, b0, a1, b1 = sub
    fg = foreground_mask(
        diff[b0 - oy : b1 - oy, a0 - ox : a1 - ox],
        sigma,
        cfg.k_sigma,
        cfg.min_threshold,
        (a0, b0),
        edge=edge_in(bg, sub) if cfg.shake_px > 0 else None,
        shake_px=cfg.shake_px,
        highpass_px=cfg.highpass_px,
    )
    if near is None:
        return fg
    cut = _grow(near, (max(1, cfg.link_px) | 1) // 2, (wx1, wy1))
    c0, d0, c1, d1 = max(cut[0], a0), max(cut[1], b0), min(cut[2], a1), min(cut[3], b1)
    n0, m0, n1, m1 = near
    mask = np.zeros((d1 - d0, c1 - c0), np.uint8)
    mask[m0 - d0 : m1 - d0, n0 - c0 : n1 - c0] = fg.mask[m0 - b0 : m1 - b0, n0 - a0 : n1 - a0]
    diff_cut = fg.diff[d0 - b0 : d1 - b0, c0 - a0 : c1 - a0]
    return ForegroundMask(diff_cut, mask, fg.threshold, (c0, d0))


def _measure(  # noqa: PLR0917 - one call site, arguments in stage order
    state: ChainState,
    bg: BackgroundModel,
    frame: Frame,
    gate: BoxXYXY | None,
    expect: Expectation | None,
    prefer: Expectation | None = None,
    gray_full: npt.NDArray[np.uint8] | None = None,
) -> tuple[Candidate | None, WingspanMeasurement | None, float, ImageYaw | None, str | None]:
    """Detect and measure in the window; returns (target, measurement, measured noise, the
    yaw the fin shows when cfg.fin_arm_m is set, why a measured span was refused when the
    station names it: REFUSED_OFF_CENTRE, else None). gray_full: the whole frame in grey, when
    the caller has it (a whole-frame search). A far track whose span this frame does not
    measure gets a bearing-only measurement on its fuselage (`_measure_bearing`)."""
    w, h = frame.size_wh
    x0, y0, x1, y1 = gate if gate is not None else (0, 0, w, h)
    if gray_full is not None and gate is None:
        gray = gray_full
    else:
        gray = to_gray(frame.image[y0:y1, x0:x1])
    diff = difference(gray, bg.mean[y0:y1, x0:x1])
    target, meas, noise, yaw, refused = _measure_span(
        state, bg, diff, (x0, y0, x1, y1), gate, expect, prefer, frame.size_wh
    )
    if meas is None:
        hold = expect
        if (
            expect is None
            and prefer is not None
            and (
                target is None
                or score_candidate(target, _span_bounds(state, w), prefer) is not None
            )
        ):
            # A whole-frame search of a tracked frame: held only while what it found does
            # not make step switch to another target.
            hold = prefer
        meas = _measure_bearing(state, diff, (x0, y0), hold, max(noise, 0.5), frame.t_capture_s)
    return target, meas, noise, yaw, refused


def _measure_bearing(  # noqa: PLR0917 - _measure's inputs
    state: ChainState,
    diff: np.ndarray,
    origin_xy: tuple[int, int],
    hold: Expectation | None,
    sigma: float,
    t_s: float,
) -> WingspanMeasurement | None:
    """The bearing-only measurement of a far track (cfg.bearing_hold_*): the fuselage blob
    within a quarter of the predicted span plus the position slack of the prediction, while
    the predicted span is below bearing_hold_span_px and the track's last span fix is at
    most bearing_hold_s old (state.recent_fixes holds span fixes only)."""
    cfg = state.cfg
    if hold is None or not hold.span_px < cfg.bearing_hold_span_px:
        return None
    if not state.recent_fixes or float(t_s) - state.recent_fixes[-1][0] > cfg.bearing_hold_s:
        return None
    track = state.track
    if track is None:
        return None
    half = 0.25 * hold.span_px + hold.slack_px
    blob = fuselage_blob(diff, origin_xy, hold.centre_uv, half, sigma, cfg.bearing_min_snr)
    if blob is None:
        return None
    pred = cfg.tracker.predict(track, float(t_s))
    nis = bearing_nis(state.cam, pred.pos_cam_m, pred.cov_cam_m2, blob.centre_uv,
                      cfg.bearing_sigma_px)  # fmt: skip
    if not nis <= BEARING_GATE_CHI2:
        # Outside the gate the filter would reject the fix and, after a few, restart the
        # track on it: a track without a range.
        return None
    return bearing_measurement(blob.centre_uv, hold.span_px)


def _measure_fix(
    state: ChainState, meas: WingspanMeasurement | None, t_s: float
) -> CameraFix | None:
    """This frame's fix from its measurement: the pinhole range of the tips (paper B
    section 2.2), or a bearing-only fix at the predicted span's range for a bearing-only
    measurement (service.tracking.bearing_hold)."""
    if meas is None:
        return None
    cfg = state.cfg
    if is_bearing_measurement(meas):
        centre = meas.tips_uv.mean(axis=0)
        range_m = math.sqrt(state.cam.fx * state.cam.fy) * cfg.wingspan_m / meas.span_px
        return bearing_fix(state.cam, centre, range_m, cfg.bearing_sigma_px, t_s)
    return fix_from_measurement(state.cam, meas, cfg.wingspan_m, t_s)


def _measure_span(  # noqa: PLR0917 - _measure's inputs
    state: ChainState,
    bg: BackgroundModel,
    diff: np.ndarray,
    window: BoxXYXY,
    gate: BoxXYXY | None,
    expect: Expectation | None,
    prefer: Expectation | None,
    size_wh: tuple[int, int],
) -> tuple[Candidate | None, WingspanMeasurement | None, float, ImageYaw | None, str | None]:
    """The wingspan measurement in the window (diff: its difference image); see _measure. The
    last element names why a measured span was refused, where the station says so
    (REFUSED_OFF_CENTRE), else None."""
    cfg = state.cfg
    w, h = size_wh
    x0, y0, x1, y1 = window
    noise = bg.noise_sigma if gate is not None else robust_noise_sigma(diff)
    sigma = max(noise, 0.5)
    fg = _foreground(bg, diff, (x0, y0, x1, y1), sigma, cfg, expect)
    high = max(cfg.k_sigma_high * sigma, cfg.min_threshold * cfg.k_sigma_high / cfg.k_sigma)
    bounds = _span_bounds(state, w)
    # The shortest span select_target can accept (shorter blobs are not measured).
    min_span = bounds[0]
    if expect is not None:
        min_span = max(min_span, max(expect.span_px, 1.0) / expect.max_span_ratio)
    target = best_candidate(fg, cfg.min_pixels, high, cfg.link_px, min_span, bounds, expect, prefer)
    # The track's expectation while it predicts a far (line-method) span, else None.
    far = expect if expect is not None and expect.span_px < cfg.line_track_span_px else None
    meas = None
    if target is not None and not (far is not None and _off(target, far)):
        meas = _measure_tips(diff, (x0, y0), target, sigma, cfg, expect, _receding(state.track))
    if meas is None and far is not None and cfg.line_at_prediction:
        # A far aircraft's blob is often joined to cloud residue around it (and then too
        # large for the gate) or missing: measure the wing line where the track predicts it.
        meas = _measure_line_at(diff, (x0, y0), far, sigma)
    if meas is None and target is None:
        return None, None, noise, None, None
    if meas is None or meas.quality < cfg.min_quality:
        return target, None, noise, None, None
    if expect is not None and not (
        1.0 / expect.max_span_ratio <= meas.span_px / expect.span_px <= expect.max_span_ratio
    ):
        # The tips ran far from the predicted span (onto a cloud edge beside a far wing, or
        # short of a wing cut by compression): not this frame's measurement of the aircraft.
        return target, None, noise, None, None
    peak = fuselage_peak(diff, (x0, y0), meas.tips_uv, sigma)
    if peak.ratio < cfg.min_fuselage_ratio:
        # A uniform line (a cloud edge): no fuselage stands out between the tips.
        return target, None, noise, None, None
    yaw = None
    if cfg.fin_arm_m is not None:
        # The range for the perspective of the fin cue: the span's, unyawed (a few % off
        # in a crab, which moves the yaw by a few hundredths of a degree).
        range_m = math.sqrt(state.cam.fx * state.cam.fy) * cfg.wingspan_m / max(meas.span_px, 1.0)
        yaw = yaw_from_fin(
            diff, (x0, y0), meas.tips_uv, sigma, cfg.wingspan_m, cfg.fin_arm_m,
            tip_chord_seen_m=cfg.tip_chord_seen_m, range_m=range_m,
        )  # fmt: skip
    if abs(peak.offset_frac) > _fuselage_offset_limit(state, meas.span_px, yaw):
        # The fuselage is far off the tips' midpoint: a tip ran along something beside the
        # wing, or a crab the chain does not measure.
        return target, None, noise, None, REFUSED_OFF_CENTRE
    if _offset_jumped(state.tip_offsets, peak.offset_frac, meas.span_px, cfg):
        # One tip latched onto something that stays put in the image (_offset_jumped).
        return target, None, noise, None, None
    tips = meas.tips_uv
    m = cfg.edge_margin_px
    if np.any(tips < m) or np.any(tips[:, 0] > w - 1 - m) or np.any(tips[:, 1] > h - 1 - m):
        # A tip at the image border: part of the wing may be outside, the span is not whole.
        return target, None, noise, None, None
    # The white-noise model misses what compression and mast shake add frame to frame.
    sigma_span = math.hypot(meas.sigma_span_px, cfg.span_noise_floor_px)
    meas = replace(meas, sigma_span_px=sigma_span, fuselage_offset_frac=peak.offset_frac)
    return target, meas, noise, yaw, None


def _fuselage_offset_limit(state: ChainState, span_px: float, yaw: ImageYaw | None) -> float:
    """How far (fraction of the span) the fuselage may stand off the tips' midpoint.

    In a crab the fuselage stands off it (up to 0.074-0.095 of the span in the bench's 20 deg
    crab), so cfg.max_fuselage_offset (0.1). Without a crab the fuselage of a measurement
    whose tips are both on the wing is within 0.034-0.051 of the span in 99 % of spans on
    each approach seed 1-12 (docs/core.md, session 15), while one tip run onto a residue
    beside the wing puts it 0.04-0.09 off (74-86 % of the spans more than 6 % long on
    held-out seeds 8 and 9 are beyond 0.05). So, when the fin cue is
    configured and shows no crab (neither this frame's fin yaw nor the track's image crab
    reaches cfg.level_crab_rad), from FIN_MIN_SPAN_PX the limit is
    cfg.max_fuselage_offset_level. Without the fin cue (no aircraft model) a crab cannot be
    told from a latched tip, nor measured and corrected: no crab is assumed, and from
    FIN_MIN_SPAN_PX the narrow limit holds too, so that a crabbed aircraft's spans are
    refused (its track is then not valid) rather than taken uncorrected. Session 16: with
    the wide limit there, the product's default let 20 deg crabs through 2-4 % long (150-203
    rows over their protection level on seed 1) and, on held-out seeds, tracks started on a
    tip latched onto residue (up to 33 rows half the range, 10.6 x the protection level)."""
    cfg = state.cfg
    if span_px < FIN_MIN_SPAN_PX:
        return cfg.max_fuselage_offset
    if cfg.fin_arm_m is None:
        return min(cfg.max_fuselage_offset, cfg.max_fuselage_offset_level)
    psi = abs(yaw.yaw_rel_los_rad) if yaw is not None else 0.0
    crab = getattr(state.track, "crab_rad", None)
    if crab is not None and math.isfinite(crab):
        psi = max(psi, abs(float(crab)))
    if psi >= cfg.level_crab_rad:
        return cfg.max_fuselage_offset
    return min(cfg.max_fuselage_offset, cfg.max_fuselage_offset_level)


def _with_chord(
    fix: CameraFix, meas: WingspanMeasurement, track: TrackState | None, cfg: ChainConfig
) -> CameraFix:
    """The fix with the span model's tip chord (service.tracking.heading).

    The configured tip_chord_seen with its corner fade (tip_corner_blur_px), unless the sun
    (cfg.sun_cam) lights the near tip's side face and lowers what shows below it
    (seen_chord_fraction, no fade): the constant is the shaded near tip's, measured in the
    chain on the bench's crabs, whose near tip is in the shade. Which tip is the near one
    comes from the track (_near_tip_yaw); only while the filter applies a yaw of the same
    sign (a crab measured but not yet applied would put the other tip's chord into g at the
    wrong yaw), and only for an approaching aircraft (the fit's case: seen from behind, the
    far tip's outermost point is its thin trailing edge)."""
    c, b = cfg.tip_chord_m, cfg.wingspan_m
    seen = _sunlit_seen(fix, track, cfg)
    if seen is None or not seen < cfg.tip_chord_seen:
        return replace(
            fix,
            chord_ratio=cfg.tip_chord_seen_m / b,
            sigma_chord_ratio=cfg.tip_chord_seen_sigma * c / b,
            chord_blur_ratio=cfg.tip_corner_blur_px / max(meas.span_px, 1.0),
        )
    return replace(
        fix,
        chord_ratio=max(seen, 0.0) * c / b,
        sigma_chord_ratio=cfg.tip_chord_lit_sigma * c / b,
        chord_blur_ratio=0.0,
    )


def _sunlit_seen(fix: CameraFix, track: TrackState | None, cfg: ChainConfig) -> float | None:
    """c_seen / c from the sun on the near tip's side face (see _with_chord), None unknown."""
    if cfg.sun_cam is None or track is None:
        return None
    yaw = _near_tip_yaw(track, cfg)
    applied = getattr(track, "yaw_rel_los_rad", None)
    if yaw is None or not (isinstance(applied, float) and applied * yaw > 0.0):
        return None
    if not float(track.x[3:] @ track.x[:3]) < 0.0:
        return None  # receding
    up = np.asarray(getattr(cfg.tracker, "up_cam", UP_CAM), dtype=np.float64)
    sun_cos = near_tip_sun_cos(
        fix.pos_cam_m, yaw, np.asarray(cfg.sun_cam, dtype=np.float64), up_cam=up
    )
    if sun_cos is None:
        return None
    return seen_chord_fraction(
        sun_cos, cfg.tip_far_seen, cfg.tip_near_shaded, cfg.tip_near_sun_slope
    )


def _near_tip_yaw(track: TrackState | None, cfg: ChainConfig) -> float | None:
    """The track's best yaw for which tip is the near one, None unknown: the yaw the
    velocity (or the line of sight) implies plus the crab the image measured
    (ApproachFilter's FilterTrack) once it is outside the filter's deadband, whether or not
    applied yet (so the chord does not flip when the filter applies it; the filter re-scales
    the track by g(new) / g(old) with one chord ratio)."""
    geo = getattr(track, "geo_yaw_rad", None)
    if track is None or not isinstance(geo, float) or not math.isfinite(geo):
        return None
    crab = getattr(track, "crab_rad", 0.0)
    deadband = float(getattr(cfg.tracker, "crab_deadband_rad", 0.1))
    measured = getattr(track, "crab_sigma_rad", None) is not None
    if measured and isinstance(crab, float) and math.isfinite(crab) and abs(crab) > deadband:
        return geo + crab
    return geo


def _measure_tips(  # noqa: PLR0917 - the stage inputs in chain order
    diff: np.ndarray,
    origin_xy: tuple[int, int],
    target: Candidate,
    sigma: float,
    cfg: ChainConfig,
    expect: Expectation | None,
    receding: bool = False,
) -> WingspanMeasurement | None:
    """The wing tips of the target, by the method for its size (receding: the track's
    aircraft flies away, see _receding).

    Tracking: the thin-line method (service.vision.line_tips) below line_span_px predicted
    span, the mask's end points refined (service.vision.wingtips) above. Searching: the mask
    method first; a blob below half of line_span_px that it cannot measure as a near wing
    goes to the line method, whose result counts only in its own regime (the line model
    ignores dihedral, so a nearer wing that the mask held only in part is not given to it).
    """
    if expect is not None:
        if expect.span_px < cfg.line_track_span_px:
            return _measure_line(diff, origin_xy, target, sigma, expect.span_px, widen=False)
        return _measure_mask(diff, origin_xy, target, sigma, cfg, receding)
    meas = _measure_mask(diff, origin_xy, target, sigma, cfg, receding)
    if target.span_px >= 0.5 * cfg.line_span_px or (
        meas is not None and meas.span_px >= cfg.line_span_px
    ):
        return meas
    line = _measure_line(diff, origin_xy, target, sigma, target.span_px, widen=True)
    return line if line is not None and line.span_px < cfg.line_span_px else None


def _receding(track: TrackState | None) -> bool:
    """Whether the track's aircraft flies away from the camera (its range grows faster than
    RECEDING_MPS by two sigma of the filter's range rate): a departure, whose tips are then
    measured with the wide across-wing window (service.vision.wingtips.WIDE_CROSS_FRACTION;
    the narrow one let a tip latch off the wing there). False without a track (an aircraft
    acquired is taken to approach, the station's case) or while its speed is unsure.
    Measured (seed-1 departure, H.264 8M): 0 wild valid rows again (3 with the narrow window
    everywhere), but < 300 m 0.214 -> 0.550 m and 281 -> 145 valid rows against the wide
    window everywhere, from the frames of each new track before its velocity shows it
    receding. Without the two sigma, held far approach tracks read as receding now and then
    (approach 300-800 m 0.86 -> 1.56 %, mp4v seed 1); the other way round (wide unless known
    to approach) 1.75 %: tracks restart at rest."""
    if track is None:
        return False
    p, v = track.x[:3], track.x[3:]
    r = float(np.linalg.norm(p))
    if not (r > 0.0 and math.isfinite(r)):
        return False
    u = p / r
    rate_sigma = math.sqrt(max(float(u @ track.p[3:, 3:] @ u), 0.0))
    return float(v @ u) - 2.0 * rate_sigma > RECEDING_MPS


def _measure_mask(  # noqa: PLR0917 - _measure_tips' inputs
    diff: np.ndarray,
    origin_xy: tuple[int, int],
    target: Candidate,
    sigma: float,
    cfg: ChainConfig,
    receding: bool = False,
) -> WingspanMeasurement | None:
    """The mask's end points refined from the grey levels (service.vision.wingtips), or None
    when the refinement fails or runs far from the blob's own span."""
    meas = measure_wingtips(
        diff, origin_xy, target, sigma, cfg.tip_iterations, wide_window=receding
    )
    if meas is None or target.aspect < cfg.min_aspect:
        return None
    if not 1.0 / MAX_SPAN_REFINE_RATIO < meas.span_px / target.span_px < MAX_SPAN_REFINE_RATIO:
        # A compact blob is a fuselage whose thin wings are lost in noise or compression:
        # its span would put the aircraft twice as far. Not a wingspan measurement.
        return None
    return meas


def _measure_line(
    diff: np.ndarray,
    origin_xy: tuple[int, int],
    target: Candidate,
    sigma: float,
    guess: float,
    *,
    widen: bool,
) -> WingspanMeasurement | None:
    """Far range: the wing as a thin line through the fuselage (service.vision.line_tips).

    The first guess of the span is the track's prediction or the mask's extent; when the
    profile finds a span far from it, the measurement is taken again with that span. widen
    (searching): a blob that is only the fuselage of a nearer aircraft has wings beyond the
    first guess's reach, so larger guesses are tried too.
    """
    e = target.crude_tips_uv[1] - target.crude_tips_uv[0]
    axis = e if target.aspect >= LINE_AXIS_MIN_ASPECT else np.array([1.0, 0.0])
    return _line_in(diff, origin_xy, target.bbox_xyxy, axis, sigma, guess, widen=widen)


def _off(target: Candidate, expect: Expectation) -> bool:
    """The candidate's centre is farther from the prediction than half the predicted span
    plus the position slack: not the tracked aircraft's own blob."""
    dist = float(np.hypot(*(target.centre_uv - expect.centre_uv)))
    return dist > 0.5 * expect.span_px + expect.slack_px


def _measure_line_at(
    diff: np.ndarray, origin_xy: tuple[int, int], expect: Expectation, sigma: float
) -> WingspanMeasurement | None:
    """Far range while tracking: the wing line through the fuselage found near the
    predicted centre (within a quarter of the predicted span plus the position slack), the
    wing taken level (a bank of 10 deg moves a 15 px half wing's tip by 2.6 px across the
    axis, inside the line method's search across it)."""
    c = expect.centre_uv
    half = 0.25 * expect.span_px + expect.slack_px
    box = (
        math.floor(c[0] - half),
        math.floor(c[1] - half),
        math.ceil(c[0] + half) + 1,
        math.ceil(c[1] + half) + 1,
    )
    axis = np.array([1.0, 0.0])
    return _line_in(diff, origin_xy, box, axis, sigma, expect.span_px, widen=False)


def _line_in(  # noqa: PLR0917 - _measure_line's inputs
    diff: np.ndarray,
    origin_xy: tuple[int, int],
    box: tuple[int, int, int, int],
    axis: npt.NDArray[np.float64],
    sigma: float,
    guess: float,
    *,
    widen: bool,
) -> WingspanMeasurement | None:
    """The line method from the fuselage found in box (see _measure_line)."""
    centre = fuselage_centre(diff, origin_xy, box)
    for g0 in (max(guess, 6.0), *((2.0 * guess, 4.0 * guess) if widen else ())):
        g = g0
        meas = measure_line_tips(diff, origin_xy, centre, axis, g, sigma)
        for _ in range(2):
            if meas is None or abs(meas.span_px / g - 1.0) < LINE_REGUESS:
                break
            g = meas.span_px
            meas = measure_line_tips(diff, origin_xy, centre, axis, g, sigma)
        if meas is not None:
            return meas
    return None


def step(state: ChainState, frame: Frame) -> tuple[ChainState, TrackOutput]:
    """Advance the chain by one frame. Returns the new state and this frame's output."""
    cfg = state.cfg
    t_s = float(frame.t_capture_s)
    guard, frozen = check_frame(state.guard, frame.image, frame.signature)
    if frozen:
        # The camera repeats its last image: nothing new was seen. Invalid at once, and the
        # chain (background, track) is left as it was.
        out = frozen_output(state.last_out, frame.seq, t_s)
        return replace(state, guard=guard, last_out=out), out
    size_wh = frame.size_wh
    bg = state.bg
    unconfirmed_since = state.unconfirmed_since_s
    if unconfirmed_since is None:
        unconfirmed_since = t_s
    stale = t_s - unconfirmed_since > cfg.reinit_after_s
    if bg is None or bg.size_wh != size_wh or stale:
        # A distant aircraft on a straight-in approach hardly moves, so a temporal background
        # absorbs it; re-initialising (compact objects erased from plain sky) finds it again.
        gray = to_gray(frame.image)
        fresh = (
            init_background_objects(gray)
            if cfg.init_objects
            else init_background(gray, cfg.init_median_px)
        )
        bg = _keep_old_inside(fresh, bg, state.keep_box)
        unconfirmed_since = t_s
    elif cfg.gain_step_frac > 0.0:
        bg = _follow_gain(bg, frame, cfg.gain_step_frac)

    track = state.track
    expect: Expectation | None = None
    prefer: Expectation | None = None
    gate: BoxXYXY | None = None
    if track is not None:
        eg = _expectation(state, track, t_s, size_wh)
        tentative = track.hits < cfg.tracker_gate_hits
        every = cfg.tentative_full_every if tentative else cfg.confirmed_full_every
        full = every > 0 and state.frames % every == 0
        if eg is not None and not full:
            expect, gate = eg
        elif eg is not None:
            # Now and then search the whole frame, so that a false lock cannot hide the
            # aircraft for long (every frame would cost a full search each time).
            prefer = eg[0]

    # search_every > 1: without a track, the whole-frame search (the costliest step of the
    # chain) runs only on every search_every-th frame. Off by default: on the seed-1 renders
    # it changed which tracks start and the figures with them (3: approach 2-sigma range
    # coverage 0.95 -> 0.87; 2: 8 wild valid rows on the departure).
    skip = track is None and cfg.search_every > 1 and state.frames % cfg.search_every != 0
    # A whole-frame search converts the whole frame to grey: the background refresh reuses it.
    gray_full = to_gray(frame.image) if gate is None and not skip else None
    if skip:
        target, meas, noise, yaw, refused = None, None, bg.noise_sigma, None, None
    else:
        if gate is None and cfg.shake_px > 0:
            bg = with_edge(bg)  # kept in the state until the next refresh replaces the mean
        elif gate is not None and expect is not None and cfg.shake_px > 0:
            # The edge map where this frame's mask is taken, kept likewise: the frames until
            # the next refresh read it from there (_foreground's edge_in).
            near = _near_box(expect, gate)
            if near is not None:
                box = _filter_box(near, gate, cfg)
                bg = with_local_edge(bg, box, LOCAL_EDGE_MARGIN_PX)
        target, meas, noise, yaw, refused = _measure(
            state, bg, frame, gate, expect, prefer, gray_full
        )
    fix: CameraFix | None = None
    if meas is not None:
        fix = _measure_fix(state, meas, t_s)
    if fix is not None and meas is not None and cfg.tip_chord_m > 0.0:
        fix = _with_chord(fix, meas, track, cfg)
    if fix is not None and yaw is not None:
        fix = replace(fix, yaw_img_rad=yaw.yaw_rel_los_rad, sigma_yaw_img_rad=yaw.sigma_rad)
    switch = (
        prefer is not None
        and target is not None
        and fix is not None
        and score_candidate(target, _span_bounds(state, size_wh[0]), prefer) is None
    )
    # A whole-frame search found a better target than the track's (even with the track's
    # bonus): the track was following something else. Start again on the new target.
    new_track = cfg.tracker.advance(None if switch else track, fix, t_s)

    keep = _track_box(state, new_track, size_wh)
    region = None
    refresh = bg.frames_since_update + 1 >= cfg.bg_update_every  # the region is read only then
    if refresh and cfg.keep_fill == "aircraft" and keep is not None and new_track is not None:
        region = _track_region(state, new_track, keep, meas)
    bg = _maybe_update_background(
        state, bg=bg, frame=frame, keep=keep, noise=noise, noise_is_fresh=gray_full is not None,
        region=region, gray=gray_full,
    )  # fmt: skip

    scatter = _recent_scatter(state, new_track, fix, restarted=switch or new_track is not track)
    consistent = _consistent(scatter, cfg)
    out = _output(
        frame, t_s=t_s, track=new_track, meas=meas, fix=fix, gate=gate, consistent=consistent
    )
    restarted = switch or new_track is not track
    fixes = _recent_fixes(state, new_track, fix, restarted=restarted)
    icfg = integrity_config(state, new_track, fixes, scatter)
    out = apply_integrity(out, new_track, icfg)
    offsets = _recent_offsets(state, t_s, meas)
    valid = out.valid and chain_rules_reason(scatter, fixes, offsets, cfg) == "ok"
    out = replace(out, valid=valid, refused=refused)
    if new_track is not None and new_track.status == TrackStatus.CONFIRMED:
        unconfirmed_since = None
    new_state = ChainState(
        state.cam, cfg, bg, new_track, t_s, keep, state.frames + 1, unconfirmed_since, scatter,
        guard, out, fixes, offsets,
    )  # fmt: skip
    return new_state, out


def chain_rules_reason(
    residuals: tuple[tuple[float, float], ...],
    fixes: tuple[tuple[float, float, float, float], ...],
    offsets: tuple[tuple[float, float, float], ...],
    cfg: ChainConfig,
) -> str:
    """The chain's own validity rules beyond the integrity monitor, in order: "ok", or the
    first that fails ("inconsistent": `_consistent`, "not-moving": `_moving`,
    "unsteady-tips": `_steady_tips`, "jumped-across-gap": `_jumped_across_gap`).
    bench/bench_validity.py tabulates them by band."""
    if not _consistent(residuals, cfg):
        return "inconsistent"
    if not _moving(fixes, cfg):
        return "not-moving"
    if not _steady_tips(offsets, cfg):
        return "unsteady-tips"
    if _jumped_across_gap(fixes, cfg):
        return "jumped-across-gap"
    return "ok"


def _recent_offsets(
    state: ChainState, t_s: float, meas: WingspanMeasurement | None
) -> tuple[tuple[float, float, float], ...]:
    """(t_s, fuselage offset from the tips' midpoint / span, span_px) of the measurements of
    the last offset_window_s, newest last. Kept across track restarts: they describe the
    image."""
    hist = state.tip_offsets
    if meas is not None and meas.fuselage_offset_frac is not None:
        hist = (*hist, (t_s, float(meas.fuselage_offset_frac), float(meas.span_px)))
    return tuple(h for h in hist if t_s - h[0] <= state.cfg.offset_window_s)


def _steady_tips(offsets: tuple[tuple[float, float, float], ...], cfg: ChainConfig) -> bool:
    """The track stands behind its position only while the fuselage keeps its place between
    the tips.

    The fuselage is the wing's root: for a rigid aircraft its offset from the tips' midpoint
    (a fraction of the span) changes only as the yaw does, slowly. A tip latched on something
    that stays put in the image (a cloud edge, the aircraft's own ghost in the background)
    while the aircraft moves makes the span grow or shrink from one side only, and the offset
    drifts at the rate the other tip moves (0.09 of the span per second on a departure at
    400 m); a tip that jumps between the wing's end and something beside it makes the offset
    scatter (by several pixels, against ~0.5 px of measurement noise at any span). Valid
    needs offset_min_fixes offsets over at least half of offset_window_s, half of them in its
    newer half (after a gap in the measurements the old ones alone do not vouch for a new
    one), whose least-squares drift is below max_offset_drift_per_s and whose RMS scatter
    about that line is below max_offset_scatter_px.
    """
    if len(offsets) < cfg.offset_min_fixes:
        return False
    t = np.asarray([o[0] for o in offsets])
    if float(t[-1] - t[0]) < 0.5 * cfg.offset_window_s:
        return False
    if int(np.sum(t >= t[-1] - 0.5 * cfg.offset_window_s)) < cfg.offset_min_fixes // 2:
        return False
    frac = np.asarray([o[1] for o in offsets])
    drift, at0 = line_fit(t - t[0], frac)
    if not (math.isfinite(drift) and abs(drift) <= cfg.max_offset_drift_per_s):
        return False
    res_px = (frac - (at0 + drift * (t - t[0]))) * np.asarray([o[2] for o in offsets])
    # RMS, not a robust spread: a few jumps among steady offsets are what it must see.
    return float(np.sqrt(np.mean(res_px**2))) <= cfg.max_offset_scatter_px


def _offset_jumped(
    offsets: tuple[tuple[float, float, float], ...],
    offset_frac: float,
    span_px: float,
    cfg: ChainConfig,
) -> bool:
    """Whether this frame's fuselage offset from the tips' midpoint (offset_frac of span_px)
    lies farther from the median of the recent offsets (_recent_offsets, at least
    offset_min_fixes of them) than max_offset_jump_px and max_offset_jump_frac of the span;
    never below offset_jump_min_span_px.

    The fuselage is measured between the tips, not from them: when one tip latches onto
    something that stays put in the image, the tips' midpoint moves by half the tip's error
    and the fuselage does not. Seed-1 departure, H.264 8 Mbit/s, frames 293-333 (237-275 m,
    130-115 px): the left tip runs 2-9.5 px long three times over ~8 frames (the sky there
    darkens by ~0.65 grey levels a frame as the bright edge of a cloud drifts past; the
    background lags it by ~10 grey levels just below-left of the tip, and keep_region holds
    that once it lies inside the aircraft's region, where it grows to 17), and the offset goes
    from -1.2 +- 0.35 px to +0.1, +1.0, +1.8 ... +3.8 px; with the true sky as the background
    no tip latches there. Those spans reached the filter, which stayed 1-1.8 m short from 240
    to 300 m. A refused span is not recorded (_recent_offsets), so the median stays the
    aircraft's own until the latch lets go or the offsets age out of offset_window_s.
    Measured (docs/core.md, session 13): departure < 300 m range RMSE H.264 0.719 -> 0.220 m,
    mp4v 0.252 -> 0.238 m; the mp4v crab 20 0.284 -> 0.427 m (a latch there that persists
    with both tips long, the offset hardly moving). Far away the refused spans were mostly
    bad ones too, but refusing them cost the mp4v approach at 300-800 m: from every span
    seed 1 0.819 -> 0.941 % (refusals at 800-1100 m, 28-39 px), from 40 px seed 3 0.434 ->
    0.691 %; from 60 px the approach seeds 1-4 are unchanged on both codecs. Near the camera
    the offset moves by itself (up to 2.3 px from the last second's median at 200-240 px, the
    departure at 130-150 m): hence the fraction of the span.
    """
    if not span_px >= cfg.offset_jump_min_span_px or len(offsets) < cfg.offset_min_fixes:
        return False
    med = median_small(np.asarray([o[1] for o in offsets], dtype=np.float64))
    jump_px = abs(offset_frac - med) * span_px
    return jump_px > max(cfg.max_offset_jump_px, cfg.max_offset_jump_frac * span_px)


def _recent_fixes(
    state: ChainState, track: TrackState | None, fix: CameraFix | None, *, restarted: bool
) -> tuple[tuple[float, float, float, float], ...]:
    """The track's recent fixes (t_s, x_m, y_m, z_m), newest last, none older than
    motion_window_s (the evidence of motion, `_moving`)."""
    if track is None:
        return ()
    cfg = state.cfg
    hist = () if restarted and track.hits <= 1 else state.recent_fixes
    if fix is not None and not is_bearing_fix(fix):
        x, y, z = (float(v) for v in fix.pos_cam_m)
        hist = (*hist, (fix.t_s, x, y, z))
    t_now = track.t_s
    return tuple(h for h in hist if t_now - h[0] <= cfg.motion_window_s)[-MAX_MOTION_FIXES:]


def _moving(fixes: tuple[tuple[float, float, float, float], ...], cfg: ChainConfig) -> bool:
    """Evidence of flight from the fixes themselves, not from the filter's model.

    A straight-line fit p(t) = a + v t per axis over the recent fixes; v's 1-sigma from the
    fit's residuals. Valid only while |v| - motion_k sigma_v (along v) >= the monitor's
    min_speed_mps. A cloud feature whose measured range jitters by a few percent has no
    trend: its fitted speed stays within its own noise, however confident the filter's
    approach model makes the track's velocity look. The filter's own evidence rule
    (service.tracking.integrity) still applies as well.
    """
    if len(fixes) < cfg.motion_min_fixes:
        return False
    a = np.asarray(fixes, dtype=np.float64)  # (n, 4)
    t = a[:, 0] - a[:, 0].mean()
    stt = float(t @ t)
    if not (a[-1, 0] - a[0, 0] >= cfg.motion_min_span_s and stt > 0):
        return False
    p = a[:, 1:] - a[:, 1:].mean(axis=0)
    v = (t @ p) / stt  # (3,)
    resid = p - np.outer(t, v)
    var_v = (resid * resid).sum(axis=0) / max(len(t) - 2, 1) / stt  # (3,)
    speed = float(np.linalg.norm(v))
    if not (math.isfinite(speed) and speed > 0):
        return False
    u = v / speed
    sigma = math.sqrt(float(u * u @ var_v))
    return speed - cfg.motion_k * sigma >= cfg.integrity.min_speed_mps


def _jumped_across_gap(
    fixes: tuple[tuple[float, float, float, float], ...], cfg: ChainConfig
) -> bool:
    """Whether the fixes after the largest gap (> gap_min_s) among the recent ones lie off
    the straight line in time of those before it by more than max_gap_jump_frac of the
    range (the median of their relative residuals), with at least motion_min_fixes fixes
    before the gap spanning motion_min_span_s.

    Across a coast nothing ties the new fixes to the old ones but the filter's gate, which
    the coast has widened. Held-out approach seed 9 (mp4v), 340 -> 300 m: after a 0.9 s
    coast the left tip came back 10-13 px long on a residue of the held background, the
    filter took the fixes (8-11 % short) and 5 rows were valid 9.7 % short, above their
    protection level. An approach's range is a straight line in time to ~0.1 % over 3 s, so
    the fixes before the gap say where the new ones should be. Only the largest gap is
    judged; False (not judged) without enough fixes before it, once they have aged out of
    the window, or on a failed fit: the other rules (`_moving`) then decide."""
    a = _fix_array(fixes, cfg.motion_min_fixes)
    if a is None:
        return False
    t = a[:, 0]
    gaps = np.diff(t)
    if gaps.size == 0:
        return False
    k = int(np.argmax(gaps))
    if not gaps[k] > cfg.gap_min_s:
        return False
    before, after = a[: k + 1], a[k + 1 :]
    if len(before) < cfg.motion_min_fixes or before[-1, 0] - before[0, 0] < cfg.motion_min_span_s:
        return False
    r_before = np.linalg.norm(before[:, 1:], axis=1)
    slope, r0 = line_fit(before[:, 0] - t[0], r_before)
    if not math.isfinite(slope):
        return False
    pred = r0 + slope * (after[:, 0] - t[0])
    if not np.all(pred > 0.0):
        return False
    rel = np.linalg.norm(after[:, 1:], axis=1) / pred - 1.0
    return abs(median_small(rel)) > cfg.max_gap_jump_frac


def _follow_gain(bg: BackgroundModel, frame: Frame, step_frac: float) -> BackgroundModel:
    """bg scaled to this frame's gain when the frame is brighter or darker than it by more
    than step_frac (median ratio, `gain_ratio`), within GAIN_RATIO_RANGE (a black or garbage
    frame is not a gain step); else bg itself. Below step_frac the running average follows
    (slow illumination change), and the chain's results are those without this stage."""
    ratio = gain_ratio(frame.image, bg)
    lo, hi = GAIN_RATIO_RANGE
    if not (lo <= ratio <= hi) or abs(ratio - 1.0) <= step_frac:
        return bg
    return with_gain(bg, ratio)


def _keep_old_inside(
    fresh: BackgroundModel, old: BackgroundModel | None, keep: BoxXYXY | None
) -> BackgroundModel:
    """A re-initialised background, but inside the tracked target's box the old one when that
    box touches the image border.

    The new background is taken from one frame, with the objects standing alone in the sky
    erased (service.vision.sky_objects); an aircraft cut by the image border (entering the
    view on a departure) is not erased, so the new background would hold its image, and the
    ghost it leaves behind would be protected by the track's own box from then on. Away from
    the border the fresh background is better (measured: keeping the old one there doubled
    the 300-800 m range error on the seed-1 approach: clouds had drifted).
    """
    if old is None or keep is None or old.size_wh != fresh.size_wh:
        return fresh
    x0, y0, x1, y1 = keep
    w, h = fresh.size_wh
    if x0 > 0 and y0 > 0 and x1 < w and y1 < h:
        return fresh
    mean = fresh.mean.copy()
    mean[y0:y1, x0:x1] = old.mean[y0:y1, x0:x1]
    return BackgroundModel(mean, fresh.noise_sigma, 0, gradient_magnitude(mean))


def integrity_config(
    state: ChainState,
    track: TrackState | None,
    fixes: tuple[tuple[float, float, float, float], ...],
    residuals: tuple[tuple[float, float], ...],
) -> IntegrityConfig:
    """The monitor's configuration for this frame: cfg.integrity with the floors and the
    bias bound the chain measures of its own track (`_bearing_floor_rad`,
    `_range_floor_frac`, `_range_bias_frac`)."""
    return replace(
        state.cfg.integrity,
        bearing_floor_rad=_bearing_floor_rad(state, track, fixes),
        range_floor_frac=_range_floor_frac(state, track, fixes, residuals),
        range_bias_frac=_range_bias_frac(state, track),
    )


def _range_bias_frac(state: ChainState, track: TrackState | None) -> float:
    """The protection level's bias bound as a fraction of the range: pl_span_bias_px over
    the span the track predicts (dR / R = d(span) / span; at least 1 px of span), and
    without the fin cue the range error of a crab up to unmeasured_crab_rad, which the chain
    then cannot see (the span shrinks by cos: 1 / cos - 1). 0 without a track in front of
    the camera."""
    if track is None or not track.x[2] > 1.0:
        return 0.0
    cfg = state.cfg
    bias = cfg.pl_span_bias_px / _track_span_px(state, track)
    if cfg.fin_arm_m is None:
        bias += 1.0 / math.cos(cfg.unmeasured_crab_rad) - 1.0
    return bias


def _track_span_px(state: ChainState, track: TrackState) -> float:
    """The span (pixels, at least 1) that the track's range predicts."""
    range_m = float(np.linalg.norm(track.x[:3]))
    return max(math.sqrt(state.cam.fx * state.cam.fy) * state.cfg.wingspan_m / range_m, 1.0)


def _range_floor_frac(
    state: ChainState,
    track: TrackState | None,
    fixes: tuple[tuple[float, float, float, float], ...] = (),
    residuals: tuple[tuple[float, float], ...] = (),
) -> float:
    """Relative 1-sigma range error that filtering cannot remove, added along the line of
    sight to the filter's own (reported covariance, protection level; paper B section 2.2:
    the range error is the span error over the span, dR / R = d(span) / span).

    The filter's covariance holds for white fix errors. The span errors of compressed video
    are not white: a tip's error follows its sub-pixel phase against the pixel and block
    grid, which changes as slowly as the image of the tip moves, so a large part of it
    persists over the filter's memory (measured on the seed 1-4 approaches: the track's
    range error is as large as the scatter of its own fixes on mp4v, ~0.75 of it on H.264
    8 Mbit/s, against a filter sigma of a quarter to a half of it). The floor therefore comes
    from what the chain sees of its own fixes, and the reported relative range 1-sigma is
    the largest of

    - the filter's sigma_f with a lower bound b / span in quadrature;
    - scatter_floor_k * s, s the robust relative scatter of the recent fixes' ranges about
      their straight line in time (`fix_scatter_frac`, the fixes of the evidence of motion);
    - residual_median_k * |m|, m the median of the relative residuals of the last fixes
      against the track (`_recent_scatter`): a track that lags a change of its fixes' bias
      (the filter's memory) sits off them by m, and one of the two is wrong by that much;

    plus the heading correction's relative error (service.tracking.heading) in quadrature.
    b is the span error that no scatter shows (a bias common to the frames of the window):
    min_span_floor_px for the mask method (the sub-pixel sampling bias of the two tips'
    edges, ~0.1 px each), line_span_floor_px for the line method below line_span_px (its
    measured span bias far away, bench/bench_far_span.py: the far range stays as unsure as
    measured), and span_floor_px while the scatter is not yet known (fewer than
    consistency_min_fixes fixes). Returned as the floor added to sigma_f^2:

        floor^2 = max((k s)^2 - sigma_f^2, (b / span)^2, (k_m m)^2 - sigma_f^2) + heading^2

    Finite and >= b / span for any input (a non-finite scatter or median is left out)."""
    cfg = state.cfg
    if track is None or not track.x[2] > 1.0:
        return 0.0
    range_m = float(np.linalg.norm(track.x[:3]))
    span_px = _track_span_px(state, track)
    line = span_px < cfg.line_span_px
    u = track.x[:3] / range_m
    var_f = max(float(u @ track.p[:3, :3] @ u), 0.0) / range_m**2
    if not math.isfinite(var_f):
        var_f = 0.0
    scatter = _fix_scatter_frac_of(fixes, cfg.consistency_min_fixes)
    if scatter is None:
        bound_px = cfg.line_span_floor_px if line else cfg.span_floor_px
        floor2 = (bound_px / span_px) ** 2
    else:
        bound_px = cfg.line_span_floor_px if line else cfg.min_span_floor_px
        scatter = min(scatter, MAX_REL_ERROR)
        floor2 = max((cfg.scatter_floor_k * scatter) ** 2 - var_f, (bound_px / span_px) ** 2)
    if len(residuals) >= cfg.consistency_min_fixes:
        # The track off the median of its own recent fixes (it lags a change of their bias,
        # or a heading factor moved it): by that much at least one of the two is wrong.
        med = median_small(np.asarray([v for _, v in residuals], dtype=np.float64))
        if math.isfinite(med):
            med = min(abs(med), MAX_REL_ERROR)
            floor2 = max(floor2, (cfg.residual_median_k * med) ** 2 - var_f)
    heading = float(getattr(track, "heading_sigma_frac", 0.0))
    if not (math.isfinite(heading) and heading > 0.0):
        heading = 0.0
    return math.sqrt(floor2 + heading**2)


def fix_scatter_frac(
    fixes: tuple[tuple[float, float, float, float], ...], min_fixes: int
) -> float | None:
    """Robust (1.4826 MAD) scatter of the fixes' relative range residuals about their
    least-squares straight line r(t) = r0 + rdot t; fixes: (t_s, x_m, y_m, z_m), at least
    min_fixes (>= 3) of them spanning some time, else None. Over the 3 s of the evidence of
    motion an approach's range is a straight line in time to ~0.1 %, so the residuals are
    the fixes' own errors except for what is constant or linear over the window."""
    a = _fix_array(fixes, min_fixes)
    if a is None:
        return None
    t = a[:, 0] - a[0, 0]
    r = np.linalg.norm(a[:, 1:], axis=1)  # (n,)
    slope, r0 = line_fit(t, r)
    fit = r0 + slope * t
    if not (math.isfinite(slope) and np.all(fit > 0.0)):
        return None
    return _robust_sd(r / fit - 1.0)


def fix_bearing_scatter_rad(
    fixes: tuple[tuple[float, float, float, float], ...], min_fixes: int
) -> float | None:
    """Robust scatter (radians) of the fixes' directions about their least-squares straight
    line in space p(t) = a + v t (a straight flight at constant speed, the fit of `_moving`):
    each residual's two components across the line of sight over the fix's range, the
    1.4826 MAD of each, combined as an RMS (one number, as the reported covariance's bearing
    floor is isotropic). None as fix_scatter_frac."""
    a = _fix_array(fixes, min_fixes)
    if a is None:
        return None
    t = a[:, 0] - a[:, 0].mean()
    stt = float(t @ t)
    if not stt > 0.0:
        return None
    pos = a[:, 1:]  # (n, 3)
    p = pos - pos.mean(axis=0)
    v = (t @ p) / stt  # (3,)
    resid = p - np.outer(t, v)  # (n, 3)
    rng = np.linalg.norm(pos, axis=1)  # (n,)
    if not np.all(rng > 0.0):
        return None
    u = pos.mean(axis=0)
    u = u / float(np.linalg.norm(u))
    h = np.cross(np.array([0.0, 1.0, 0.0]), u)
    if not float(np.linalg.norm(h)) > 1e-9:
        return None
    h = h / float(np.linalg.norm(h))
    w = np.cross(u, h)
    sh, sv = _robust_sd(resid @ h / rng), _robust_sd(resid @ w / rng)
    if sh is None or sv is None:
        return None
    return math.sqrt(0.5 * (sh * sh + sv * sv))


# The two scatters of the chain's own recent fixes (a tuple of float tuples, hashable), kept
# for the last few: 44 % of the seed-1 approach's frames add no fix and keep the last ones
# (pure functions of their arguments: the same values, ~0.1 ms a frame each the less).
_fix_scatter_frac_of = functools.lru_cache(maxsize=2)(fix_scatter_frac)
_fix_bearing_scatter_of = functools.lru_cache(maxsize=2)(fix_bearing_scatter_rad)


def _fix_array(
    fixes: tuple[tuple[float, float, float, float], ...], min_fixes: int
) -> npt.NDArray[np.float64] | None:
    """The fixes as an (n, 4) array, if there are at least max(min_fixes, 3), all finite and
    within MAX_FIX_ABS (no sum of squares of them overflows)."""
    if len(fixes) < max(min_fixes, 3):
        return None
    a = np.asarray(fixes, dtype=np.float64)  # (n, 4)
    if not (a.ndim == 2 and a.shape[1] == 4 and np.all(np.isfinite(a))):
        return None
    return a if float(np.abs(a).max()) <= MAX_FIX_ABS else None


def _robust_sd(x: npt.NDArray[np.float64]) -> float | None:
    """1.4826 MAD of x (n,), None if not finite."""
    med = median_small(x)
    s = 1.4826 * median_small(np.abs(x - med))
    return s if math.isfinite(s) else None


def _bearing_floor_rad(
    state: ChainState,
    track: TrackState | None,
    fixes: tuple[tuple[float, float, float, float], ...] = (),
) -> float:
    """The 1-sigma direction error that filtering cannot remove, added across the line of
    sight to the reported covariance: as `_range_floor_frac` along it, the reported
    bearing 1-sigma is at least bearing_scatter_k times the fixes' own direction scatter
    about their straight line (fix_bearing_scatter_rad; the tips' image positions carry
    errors as slow as the span's), and the floor never below bearing_floor_px / fx (mast
    shake, which no filter averages away):

        floor^2 = max((k s_b)^2 - sigma_fb^2, (bearing_floor_px / fx)^2)

    sigma_fb^2: the filter's variance across the line of sight (the mean of its two axes)
    over R^2. Finite and >= bearing_floor_px / fx for any input."""
    cfg = state.cfg
    bound = max(cfg.bearing_floor_px, 0.0) / state.cam.fx
    if track is None or not track.x[2] > 1.0:
        return bound
    scatter = _fix_bearing_scatter_of(fixes, cfg.consistency_min_fixes)
    if scatter is None:
        return bound
    pos = track.x[:3]
    range_m = float(np.linalg.norm(pos))
    u = pos / range_m
    cov = track.p[:3, :3]
    var_f = 0.5 * max(float(np.trace(cov)) - float(u @ cov @ u), 0.0) / range_m**2
    if not math.isfinite(var_f):
        var_f = 0.0
    scatter = min(scatter, MAX_REL_ERROR)
    return math.sqrt(max((cfg.bearing_scatter_k * scatter) ** 2 - var_f, bound**2))


def _recent_scatter(
    state: ChainState, track: TrackState | None, fix: CameraFix | None, *, restarted: bool
) -> tuple[tuple[float, float], ...]:
    """The recent fixes' (t_s, relative range residual r_meas / r_track - 1), newest last:
    at most consistency_fixes of them, none older than consistency_window_s. r_meas is the
    fix's range as the track used it, times its heading factor (a 20 deg crab shortens the
    range by 4 %: not an inconsistency)."""
    if track is None:
        return ()
    cfg = state.cfg
    hist = () if restarted and track.hits <= 1 else state.range_residuals
    if fix is not None and not is_bearing_fix(fix):
        r_track = float(np.linalg.norm(track.x[:3]))
        factor = float(getattr(track, "heading_factor", 1.0))
        if not (math.isfinite(factor) and factor > 0.0):
            factor = 1.0
        hist = (*hist, (track.t_s, fix.range_m * factor / max(r_track, 1e-6) - 1.0))
    t_now = track.t_s
    return tuple(h for h in hist if t_now - h[0] <= cfg.consistency_window_s)[
        -cfg.consistency_fixes :
    ]


def _consistent(residuals: tuple[tuple[float, float], ...], cfg: ChainConfig) -> bool:
    """The track stands behind its position only if its recent fixes agree with it.

    Robust scatter (1.4826 MAD) and median of the recent relative range residuals both below
    max_range_scatter. At long range, where thin wings come and go in noise and compression,
    the measured span jumps by tens of percent from frame to frame: the filtered position is
    then not trustworthy, however smooth it looks. The window is in time and in count, so a
    slow frame rate (a loaded live station) still reaches the minimum number of fixes.
    """
    if len(residuals) < min(cfg.consistency_fixes // 2, cfg.consistency_min_fixes):
        return False
    r = np.asarray([v for _, v in residuals])
    med = median_small(r)
    mad = 1.4826 * median_small(np.abs(r - med))
    return mad < cfg.max_range_scatter and abs(med) < cfg.max_range_scatter


def _maybe_update_background(
    state: ChainState,
    *,
    bg: BackgroundModel,
    frame: Frame,
    keep: BoxXYXY | None,
    noise: float,
    noise_is_fresh: bool,
    region: npt.NDArray[np.bool_] | None = None,
    gray: npt.NDArray[np.uint8] | None = None,
) -> BackgroundModel:
    """Blend the frame into the background every bg_update_every frames (full frame).

    region: the aircraft's shape inside keep (keep_fill="aircraft"): only it keeps the old
    background, the rest of the box is blended like the sky around it. gray: the frame in
    grey if the caller has it.

    The refresh's noise estimate is taken against the background the frame was just blended
    into, so it reads the difference's noise times (1 - alpha): 0.76 at bg_alpha_per_s 2,
    the rate the thresholds (k_sigma, min_threshold, ...) were tuned with. A faster blend
    lowers it further (0.56 at 4 per second: on H.264, which keeps the sensor noise, half
    the span fixes were lost), so bg_alpha_per_s cannot be changed alone (docs/core.md,
    session 18)."""
    cfg = state.cfg
    n = bg.frames_since_update + 1
    sigma = 0.8 * bg.noise_sigma + 0.2 * noise if noise_is_fresh else bg.noise_sigma
    if n < cfg.bg_update_every:
        return replace(bg, noise_sigma=sigma, frames_since_update=n)
    dt = 1.0 / 30.0
    if state.last_t_s is not None:
        dt = max(1e-3, float(frame.t_capture_s) - state.last_t_s)
    alpha = min(1.0, 1.0 - (1.0 - min(cfg.bg_alpha_per_s * dt, 1.0)) ** n)
    if gray is None:
        gray = to_gray(frame.image)
    boxes = () if keep is None or region is not None else (keep,)
    fill = "coons" if cfg.keep_fill == "aircraft" else cfg.keep_fill
    new = update_background(bg, gray, alpha, boxes, fill)
    if keep is not None and region is not None:
        # keep_region on the box alone (it copies the whole mean it is given); new.mean is
        # this refresh's own array, seen by no one yet, so the box is written back into it.
        x0, y0, x1, y1 = keep
        box = (0, 0, x1 - x0, y1 - y0)
        inner = keep_region(
            BackgroundModel(new.mean[y0:y1, x0:x1], new.noise_sigma),
            BackgroundModel(bg.mean[y0:y1, x0:x1], bg.noise_sigma),
            gray[y0:y1, x0:x1], box, region,
        )  # fmt: skip
        new.mean[y0:y1, x0:x1] = inner.mean
    # Noise from a 4x sub-sample (the estimator sub-samples anyway): a fraction of the cost.
    fresh = robust_noise_sigma(difference(gray[::4, ::4], new.mean[::4, ::4]), step=1)
    return BackgroundModel(new.mean, 0.7 * sigma + 0.3 * fresh, 0, new.edge)


def _output(
    frame: Frame,
    *,
    t_s: float,
    track: TrackState | None,
    meas: WingspanMeasurement | None,
    fix: CameraFix | None,
    gate: BoxXYXY | None,
    consistent: bool = True,
) -> TrackOutput:
    if meas is not None and meas.bearing_only:
        meas = None  # no span was measured: the bearing-only fix says what was
    if track is None:
        return TrackOutput(
            frame.seq, t_s, False, TrackStatus.SEARCHING, measurement=meas, fix=fix, gate_xyxy=gate
        )
    cov = track.p[:3, :3].copy()
    return TrackOutput(
        seq=frame.seq,
        t_s=t_s,
        valid=track.status == TrackStatus.CONFIRMED and consistent,
        status=track.status,
        pos_cam_m=track.x[:3].copy(),
        vel_cam_mps=track.x[3:].copy(),
        cov_cam_m2=cov,
        protection_level_m=None,  # set by the integrity monitor (service.tracking.integrity)
        measurement=meas,
        fix=fix,
        gate_xyxy=gate,
        cov_vel_cam_m2ps2=track.p[3:, 3:].copy(),
    )
