"""Wing tips of a distant aircraft seen as a thin line (paper B section 2.1, step 3, far range).

Beyond ~1 km the wing is a line a fraction of a pixel thick with a few grey levels of
contrast: the binary mask keeps the fuselage and at best pieces of the wing, so the mask's end
points (and the area refinement started from them, service.vision.wingtips) do not find the
tips. Here the wing is measured from the grey levels alone, starting from the fuselage:

1. sample the signed difference on a grid aligned with the wing axis through the fuselage
   (s along the wing, t across it, half-pixel steps);
2. subtract, for every s, the median of the samples beside the wing (|t| >= BASE_INNER_PX):
   compressed video adds block-wise offsets of a few grey levels, as large as a far wing's
   contrast, and drifting clouds leave smooth residuals; both are flat across a few pixels;
3. find the wing's offset t0 across the axis and sum a narrow band around it: the profile
   p(s) (grey levels x pixels per unit s);
4. per side, walk out from the fuselage until the smoothed profile stays below half of the
   wing's plateau (the median of p over the wing's outer half), then refine that edge with
   the area method of service.vision.wingtips: e = s_a + sum_{s >= s_a} p(s) / P over a short
   window around the edge, P the plateau just inside it. The wing thins towards its tip
   (taper), so P is taken as a ramp fitted to the plateau samples, integrated from s_a
   to the edge: a flat plateau from further inside would put the edge short.

Error budget (bench/bench_far_span.py: the seed-1 approach rendered with and without the
aircraft, the method given the true centre, axis and span; span error median / standard
deviation in px, 250-300 m runs at ~2.8, 2.5, 2.2, 2.0, 1.7, 1.5 km):
- the method alone (noise-free render: taper, fuselage, tail and gear beside the wing, PSF,
  pixel phase, jitter): -0.6, -0.7, +0.1, +0.1, +0.35, +0.1 / 0.2-0.45; at ~2.8 km it finds
  the wing in 35 of 60 frames (the fuselage's blurred skirt fills most of the half span);
- white sensor noise (1.6 DN): small bias, 0.7-1.2 px scatter, few frames beyond 2.5 km;
- mp4v (decoded - decoded without aircraft): -0.75, -0.9, -1.5, -1.3 px at 2.2-1.5 km with
  1.6-1.8 px scatter, and almost nothing beyond 2.5 km. This is the codec's quantisation:
  the wing is 3-5 grey levels deep, as deep as the error the codec leaves on its 8x8
  blocks, so the faint outer wing is removed or holed (the walk then stops at a hole, or
  the area window loses part of the tip). Always short, so it does not average out: its
  mean over 5 s of frames still has a 0.9 px RMS. MJPEG at OpenCV's default quality is
  no better. Narrower bands, a baseline fitted across the wing, a longer end run, clipping
  the codec's ringing beyond the tip, the longer half doubled, and a blurred-ramp model fit
  of the edge were measured and do not reduce it (the model fit is worse); a fuselage
  exclusion of 0.16 x span + 1 px (the tailplane's half span plus the blur) lowers it by
  ~0.3 px mostly by losing the hard frames (with a fallback to the current one the bias
  returns) and loses the track beyond 2.25 km;
- the chain (its background, detection and track, seed-1 3000 -> 1200 m clip,
  bench_far_span.py --track): medians +0.35, +0.14, -1.07, -1.39, +0.35, -1.07 px in the
  250 m bands from 1.25 to 2.75 km, robust scatter 0.7-1.8 px; the fixes it accepts are
  +8 to +10 % long in range at 1.75-2.25 km. In front of a cloud (bench_tracking's
  approach) the method measures 47-51 of 60 frames at 2-2.2 km against an ideal background
  (bench_far_span.py --end-range-m 100) but 4-17 % of the frames at 1.75-2.5 km against the
  chain's, whose background holds the aircraft (a fuselage ghost 30-70 grey levels deep)
  while no track protects it.
LINE_TIP_FLOOR_PX carries the frame-to-frame scatter into the reported sigma (the part that
is white enough for the filter); service.pipeline's line_span_floor_px carries the part
that does not average out.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import numpy.typing as npt

from service.tracking.output import WingspanMeasurement
from service.vision.background import F32Array
from service.vision.sampling import sample_grid
from service.vision.small_stats import median_small

FloatArray = npt.NDArray[np.float64]

STEP_PX = 0.5
# Across the wing: band summed into the profile (half width) and the side samples that give
# the per-s baseline, pixels from the wing's line.
BAND_HALF_PX = 1.5
BASE_INNER_PX = 3.5
BASE_OUTER_PX = 6.0
# Largest offset of the wing's line from the fuselage centre across the axis, pixels.
MAX_LINE_OFFSET_PX = 2.5
# The profile is sampled out to this multiple of the half span guess (plus a margin).
REACH = 1.6
REACH_MARGIN_PX = 6.0
# Fuselage half width as a fraction of the span (at least FUSELAGE_MIN_PX): the wing's
# plateau and the outward walk start beyond it.
FUSELAGE_FRAC = 0.15
FUSELAGE_MIN_PX = 2.5
# Consecutive samples below half the plateau that end the wing.
END_RUN = 3
# Area window around the edge (inside, outside) and the plateau stretch inside it, pixels.
TAIL_INNER_PX = 1.5
TAIL_OUTER_PX = 2.5
PLATEAU_PX = 4.0
EDGE_PASSES = 4
# Taper model of the edge: fitted on at least RAMP_MIN_SAMPLES plateau samples, the wing may
# lose at most RAMP_MAX_DROP of its plateau contrast over PLATEAU_PX.
RAMP_MIN_SAMPLES = 5
RAMP_MAX_DROP = 0.5
# Per-tip scatter that the white-noise model does not see (compression), pixels; measured
# (see the module docstring): span scatter ~1.2 px -> ~0.85 px per tip.
LINE_TIP_FLOOR_PX = 0.85
# The smallest plateau signal-to-noise accepted, and the largest fuselage offset from the
# tips' midpoint as a fraction of the span (a cloud feature is rarely symmetric).
MIN_SNR = 3.0
MAX_ASYMMETRY = 0.3


def _edge(so: FloatArray, po: FloatArray, e: float, s_min: float) -> tuple[float, float] | None:
    """Area-method edge from a first estimate e on one side's outward profile (so, po).

    Returns (edge s, plateau P) or None when the window or the plateau is unusable.
    """
    plateau = math.nan
    for _ in range(EDGE_PASSES):
        tail = (so >= e - TAIL_INNER_PX) & (so <= e + TAIL_OUTER_PX)
        plat = (so < e - TAIL_INNER_PX) & (so >= max(e - TAIL_INNER_PX - PLATEAU_PX, s_min))
        if int(tail.sum()) < 2 or int(plat.sum()) < 2:
            return None
        plateau = median_small(po[plat])
        if not plateau > 0:
            return None
        first = float(so[tail][0]) - 0.5 * STEP_PX
        area = STEP_PX * float(po[tail].sum())
        slope = 0.0
        if int(plat.sum()) >= RAMP_MIN_SAMPLES:
            # The wing thins towards its tip: P(s) = plateau + slope (s - s_plat), slope <= 0,
            # and the tail's area is that ramp integrated from `first` to the edge.
            s_pl = so[plat]
            slope = min(float(np.polyfit(s_pl - s_pl.mean(), po[plat], 1)[0]), 0.0)
            slope = max(slope, -RAMP_MAX_DROP * plateau / PLATEAU_PX)
            plateau = float(np.mean(po[plat]))
            s_c = float(s_pl.mean())
        e_new = first + area / plateau
        if slope < 0.0:
            for _ in range(4):
                p_mean = plateau + slope * (0.5 * (first + e_new) - s_c)
                if not p_mean > 0:
                    return None
                e_new = first + area / p_mean
        e = e_new
        if not s_min <= e <= float(so[-1]):
            return None
    return e, plateau


def _side(
    s: FloatArray, p: FloatArray, direction: float, span_px: float
) -> tuple[float, float] | None:
    """One side's edge distance from the centre and its plateau, or None."""
    idx = np.nonzero(direction * s >= 0)[0]
    idx = idx[np.argsort(direction * s[idx])]
    so, po = direction * s[idx], p[idx]
    fuselage = max(FUSELAGE_MIN_PX, FUSELAGE_FRAC * span_px)
    outer_wing = (so > fuselage) & (so < 0.45 * span_px)
    if not np.any(outer_wing):
        return None
    plateau = median_small(po[outer_wing])
    if not plateau > 0:
        return None
    smooth = np.convolve(po, np.ones(3) / 3.0, mode="same")
    below = 0
    start = int(np.searchsorted(so, fuselage))
    for k in range(start, len(so)):
        below = below + 1 if smooth[k] < 0.5 * plateau else 0
        if below >= END_RUN:
            e0 = float(so[k - below + 1]) - 0.5 * STEP_PX
            return _edge(so, po, e0, fuselage)
    return None


def measure_line_tips(  # noqa: PLR0917 - the stage inputs, in the order of the chain
    diff: F32Array,
    origin_xy: tuple[int, int],
    centre_uv: FloatArray,
    axis_uv: FloatArray,
    span_guess_px: float,
    noise_sigma: float,
) -> WingspanMeasurement | None:
    """Tips of a thin wing through the fuselage at centre_uv along axis_uv (unit, (2,)).

    diff: (h, w) signed frame - background, window at origin_xy; span_guess_px: the span
    expected (track prediction, or a first measurement); noise_sigma: per-pixel noise of diff.
    None when the profile shows no wing on either side or the result is implausible.
    """
    if not (span_guess_px > 0 and math.isfinite(span_guess_px)):
        return None
    axis = np.asarray(axis_uv, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    if axis[0] < 0:
        axis = -axis
    normal = np.array([-axis[1], axis[0]])
    reach = 0.5 * REACH * span_guess_px + REACH_MARGIN_PX
    s = np.arange(-reach, reach + 1e-9, STEP_PX)
    t = np.arange(-BASE_OUTER_PX, BASE_OUTER_PX + 1e-9, STEP_PX)
    grid = (
        np.asarray(centre_uv, dtype=np.float64)[None, None, :]
        + s[:, None, None] * axis[None, None, :]
        + t[None, :, None] * normal[None, None, :]
    )  # (n_s, n_t, 2)
    d = sample_grid(diff, origin_xy, grid).astype(np.float64)  # (n_s, n_t)
    d = d - np.median(d[:, np.abs(t) >= BASE_INNER_PX], axis=1)[:, None]
    core = np.abs(s) <= max(2.0, 0.1 * span_guess_px)
    sign = 1.0 if float(d[core][:, np.abs(t) <= 2.0].sum()) >= 0 else -1.0
    d = sign * d
    wing = (np.abs(s) > FUSELAGE_FRAC * span_guess_px) & (np.abs(s) < 0.5 * span_guess_px)
    if not np.any(wing):
        return None
    across = np.convolve(d[wing].sum(axis=0), np.ones(3) / 3.0, mode="same")
    near = np.abs(t) <= MAX_LINE_OFFSET_PX
    t0 = float(t[near][int(np.argmax(across[near]))])
    band = np.abs(t - t0) <= BAND_HALF_PX + 1e-9
    p = d[:, band].sum(axis=1) * STEP_PX  # (n_s,)
    sigma_row = noise_sigma * math.sqrt(float(band.sum()) * STEP_PX)
    left = _side(s, p, -1.0, span_guess_px)
    right = _side(s, p, 1.0, span_guess_px)
    if left is None or right is None:
        return None
    (e_l, p_l), (e_r, p_r) = left, right
    span = e_l + e_r
    snr = min(p_l, p_r) / max(sigma_row, 1e-6)
    if snr < MIN_SNR or abs(e_r - e_l) > MAX_ASYMMETRY * span:
        return None
    tips = np.array([centre_uv - e_l * axis + t0 * normal, centre_uv + e_r * axis + t0 * normal])
    # White noise of the area sums (a ~4 px window) plus the compression floor, per tip.
    white = sigma_row * math.sqrt((TAIL_INNER_PX + TAIL_OUTER_PX) / STEP_PX) * STEP_PX
    var_tip = [(white / p) ** 2 + LINE_TIP_FLOOR_PX**2 for p in (p_l, p_r)]
    sigma_span = math.sqrt(sum(var_tip))
    quality = float(snr / (snr + 5.0) * min(1.0, span / 12.0))
    return WingspanMeasurement(np.asarray(tips, dtype=np.float64), float(span), sigma_span, quality)


def fuselage_centre(
    diff: F32Array, origin_xy: tuple[int, int], bbox_xyxy: tuple[int, int, int, int]
) -> FloatArray:
    """(2,) frame pixel of the strongest compact contrast in the box (3x3-smoothed |diff|
    maximum, then its |diff|-weighted centroid over 5x5): the fuselage of a far aircraft."""
    ox, oy = origin_xy
    x0, y0, x1, y1 = bbox_xyxy
    x0, y0 = max(x0 - ox, 0), max(y0 - oy, 0)
    x1, y1 = min(x1 - ox, diff.shape[1]), min(y1 - oy, diff.shape[0])
    a = np.abs(diff[y0:y1, x0:x1])
    if a.size == 0:
        return np.array([float(x0 + ox), float(y0 + oy)])
    sm = cv2.blur(a, (3, 3))
    iy, ix = np.unravel_index(int(np.argmax(sm)), sm.shape)
    ya, yb = max(iy - 2, 0), min(iy + 3, a.shape[0])
    xa, xb = max(ix - 2, 0), min(ix + 3, a.shape[1])
    w = a[ya:yb, xa:xb].astype(np.float64)
    yy, xx = np.mgrid[ya:yb, xa:xb]
    tot = float(w.sum())
    if tot <= 0:
        return np.array([float(ix + x0 + ox), float(iy + y0 + oy)])
    return np.array(
        [
            float((w * xx).sum() / tot) + x0 + ox,
            float((w * yy).sum() / tot) + y0 + oy,
        ]
    )
