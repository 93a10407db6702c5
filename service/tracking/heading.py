"""Heading-error compensation of the wingspan range (paper B section 3.4, Table 3).

Paper B assumes the wing is perpendicular to the line of sight. When the aircraft's wing
makes an angle psi with the plane perpendicular to the line of sight (unit vector u), the
wing tips subtend theta ~= b cos(psi) / R, so the range R_meas = b / theta measured under
paper B's assumption is too long by 1 / cos(psi) (paper B's correction, Table 3).

The tips the vision finds are the outermost points of the silhouette, not the tips'
mid-chord points (where the wingspan b is defined): yawed by psi, each tip's chord c
projects c/2 |sin psi| beyond it. The measured span is therefore

    w(psi) = (f / R) (b cos psi + c_seen |sin psi|)                 (span model)

with c_seen = (c / 2) (f_far + f_near) the part of the tip chord the area method
(service.vision.wingtips) measures beyond the two mid-chord points. What each tip shows
was measured on noiseless renders (bench/bench_tip_chord.py: the bench scenarios at
120-400 m, yaw 2-21 deg, the sun at four azimuths, the simulator's white aircraft, tip
chord 0.9 m; see docs/core.md), and it follows the tip's geometry and lighting, not the
size of the corner against the blur:
- the far tip's outermost point is its leading-edge corner, the end of the wing's own front
  faces: f_far 0.66-1.04 (0.79 median over corners >= 1 px) whatever the sun, the range or
  the yaw;
- the near tip's outermost point is its trailing-edge corner, beyond its side face (the end
  cap, normal along the wing out of the tip, seen obliquely): f_near follows that face's
  contrast. Shaded, it is dark like the wing's front and f_near is 0.4-1.0; sunlit, a white
  face approaches the bright sky, the corner fades out and the wing's front faces, which
  end at the leading-edge corner (inboard of the mid-chord point on this tip), make the tip
  read short: f_near -0.15 to -0.54. Lambert's law makes the face's radiance linear in the
  sun's cosine on it: f_near = 0.52 - 1.19 max(cos, 0) (seen_chord_fraction; residual RMS of
  c_seen / c 0.095 over the 48 noiseless cases with corners >= 0.3 px, against 0.20 for one
  constant). Corners of 0.2-0.3 px show the same fractions as 1-3 px ones.
The range correction is

    R = g(psi) R_meas,    g(psi) = cos psi + k w |sin psi|,    k = c_seen / b

(k = 0 is paper B's cos psi). The chain (service.pipeline) uses one configured c_seen, 0.6 c
(the bench crabs' shaded near tip), with w in [0, 1], a fade of a corner e = k |sin psi| / 2
small against r0 (tip_corner_blur_px over the span) (span_factor); given the sun's
direction it lowers c_seen to seen_chord_fraction's where the near tip's side face is sunlit
(no fade then). The fade is empirical: the noiseless renders show none; on the bench it
stands in for the sunlit near tip of the small-yaw scenarios (crab 0, the approach, the
departure) and for a span shortfall of the chain at 450-600 m that is not the chord (the
approach's spans there are ~0.4 px short on mp4v, H.264 and FFV1 alike, at 2 deg of yaw,
while its noiseless spans are within 0.1 px).

Where the wing points comes from the track: in straight flight without crab the wing is
horizontal and perpendicular to the velocity, d = normalise(v x up), psi = asin(d . u); in a
crab (wind from the side turns the body, not the path) the track
cannot see it and the image must (yaw_from_fin: the fin stands off the tips' midpoint).

Uncertainty: sigma_g^2 = (the RMS of g(psi +- sigma_psi) - g(psi))^2 + (|sin psi| sigma_k)^2
(span_factor_sigma; g is flat at tan psi = k and kinked at 0). The yaw and c_seen errors are
systematic over seconds (a bias of the fin cue, the lighting of a tip), so the filter does
not average them away: the chain reports sigma_g as a range floor (service.pipeline).

Pure functions, camera frame (x right, y down, z forward), SI units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from service.tracking.kalman import FloatArray
from service.tracking.output import CameraFix

# Camera frame "up" (y is down); a level camera's up axis.
UP_CAM = np.array([0.0, -1.0, 0.0])
# yaw_from_fin: the fin's pixels must stand out by this fraction of the wing's contrast
# (cloud residue drifting behind the aircraft is a few grey levels, the aircraft tens; a
# fin lit from the side showed ~20 % of the wing's contrast on the simulator's approach).
FIN_CONTRAST_FRAC = 0.12
# yaw_from_fin reads nothing below this span (pixels): the fin's offset moves by span * arm /
# b * 0.017 px per degree (0.3 px at 40 px), and on the simulator's approach beyond 800 m
# (span < 40 px) fewer than 60 % of its readings were within 5 deg. Nor beyond
# FIN_MAX_YAW_RAD: no aircraft lands crabbed by more than ~35 deg.
FIN_MIN_SPAN_PX = 40.0
FIN_MAX_YAW_RAD = 0.6
# yaw_from_fin looks for the fin up to this height above the wing line (fraction of the
# span). The fin top of a light aircraft or UAV stands at most ~0.15 span above its wing
# (high wing ~0.06, low wing ~0.13; the simulator's 0.06-0.10 in the chain's silhouette).
# A peak whose column of silhouette pixels reaches it, or runs into the patch's top edge,
# is not a fin but something that goes on above the aircraft, and gives no reading
# (session 15, held-out approach seed 9: a stale background patch joined to the fuselage,
# 0.26-0.37 span tall beside it, read as a 24-32 deg crab; the filter applied it and valid
# rows were 8-9 % short while every fix was within 1 %).
FIN_MAX_HEIGHT_FRAC = 0.2


# The span model with the two tips apart (bench/bench_tip_chord.py: noiseless renders of the
# bench scenarios at 120-400 m, the sun at four azimuths; see the module docstring). Of an
# approaching aircraft the far tip's outermost point is its leading-edge corner, the outline
# of the wing's own front faces: it shows TIP_FAR_SEEN of its half chord (0.66-1.04 over
# yaws 3-18 deg, ranges and suns). The near tip's outermost point is its trailing-edge corner
# beyond its side face (the tip's end cap, normal along the wing, out of the tip), and how
# much of it shows follows that face's contrast: shaded, it is as dark as the wing's front
# and shows TIP_NEAR_SHADED; sunlit, a white aircraft's side face approaches the sky's
# brightness and fades out, the tip reading short of its mid-chord point (-0.15 to -0.54)
# (Lambert: linear in the sun's cosine on that face, TIP_NEAR_SUN_SLOPE per unit). Fitted
# on the simulator's white aircraft under a clear sky (residual RMS of c_seen / c 0.095,
# against 0.20 for one constant); another paint or an overcast sky changes both.
TIP_FAR_SEEN = 0.79
TIP_NEAR_SHADED = 0.52
TIP_NEAR_SUN_SLOPE = 1.19


@dataclass(frozen=True, slots=True)
class HeadingCorrection:
    """factor: g(psi) = cos(psi) + k |sin(psi)| applied to the range; yaw_rel_los_rad: psi
    (signed, + = right wing tip farther); sigma_factor: 1-sigma of g."""

    factor: float
    yaw_rel_los_rad: float
    sigma_factor: float


def span_factor(psi_rad: float, chord_ratio: float = 0.0, blur_ratio: float = 0.0) -> float:
    """g(psi) = cos(psi) + k w |sin(psi)|: the measured span over the span of a wing that
    faces the camera, k = c_seen / b (the span model of the module docstring).

    w = x^2 / (x^2 + 1), x = (e / r0)^2, with e = k |sin psi| / 2 the corner each tip adds
    and r0 = blur_ratio (the image blur of a thin corner, over the span): a corner much
    smaller than the blur does not reach the detection threshold (w -> 0), one a few times
    larger shows in full; steep, because a thin corner also loses contrast as it shrinks."""
    s = abs(math.sin(psi_rad))
    w = 1.0
    if blur_ratio > 0.0:
        x = (0.5 * chord_ratio * s / blur_ratio) ** 2
        w = x * x / (x * x + 1.0)
    return math.cos(psi_rad) + chord_ratio * w * s


def span_factor_sigma(
    psi_rad: float,
    sigma_psi_rad: float,
    chord_ratio: float = 0.0,
    sigma_ratio: float = 0.0,
    blur_ratio: float = 0.0,
) -> float:
    """1-sigma of g(psi) for a yaw error sigma_psi_rad and a chord ratio error sigma_ratio.

    The yaw term is the RMS of g(psi +- sigma_psi) - g(psi), not the first-order slope: with
    a chord term g is flat where tan(psi) = k and kinked at psi = 0, where a slope would say
    nothing or too much."""
    g0 = span_factor(psi_rad, chord_ratio, blur_ratio)
    up = span_factor(psi_rad + sigma_psi_rad, chord_ratio, blur_ratio) - g0
    down = span_factor(psi_rad - sigma_psi_rad, chord_ratio, blur_ratio) - g0
    yaw = math.sqrt(0.5 * (up * up + down * down))
    if chord_ratio > 0.0:
        # The chord ratio's error scales the chord term (w varies little with k for it).
        chord = (span_factor(psi_rad, chord_ratio, blur_ratio) - math.cos(psi_rad)) / chord_ratio
    else:
        chord = abs(math.sin(psi_rad))
    return math.hypot(yaw, chord * sigma_ratio)


def seen_chord_fraction(
    sun_cos: float,
    far_seen: float = TIP_FAR_SEEN,
    near_shaded: float = TIP_NEAR_SHADED,
    near_sun_slope: float = TIP_NEAR_SUN_SLOPE,
) -> float:
    """c_seen / c_tip of the span model from the lighting of the near tip's side face.

    The span holds (c / 2) |sin psi| of each tip's chord times what shows of its outer
    corner: f_far of the far tip's leading-edge corner, f_near = near_shaded -
    near_sun_slope max(sun_cos, 0) of the near tip's (sun_cos: the cosine of the sun on the
    near tip's side face, whose normal points along the wing out of that tip). So c_seen / c
    = (f_far + f_near) / 2 (module constants: the simulator's white aircraft)."""
    f_near = near_shaded - near_sun_slope * max(sun_cos, 0.0)
    return 0.5 * (far_seen + f_near)


def near_tip_sun_cos(
    pos_cam_m: FloatArray,
    yaw_rel_los_rad: float,
    sun_cam: FloatArray,
    *,
    up_cam: FloatArray = UP_CAM,
    min_yaw_rad: float = 0.002,
) -> float | None:
    """The sun's cosine on the near wing tip's side face (seen_chord_fraction's sun_cos) of
    an approaching aircraft at pos_cam_m yawed by psi = yaw_rel_los_rad (HeadingCorrection's
    sign: psi > 0, the right tip is the farther), or None when |psi| < min_yaw_rad (no tip is
    the near one) or the inputs are not finite.

    The wing is level: its direction d (towards the right tip) is horizontal with d . u =
    sin psi, d = cos psi (up x u_h) + sin psi u_h (u_h: the line of sight u made horizontal;
    for psi = 0, d = up x u_h is wing_direction_cam's for a velocity along -u). The near
    tip's side face points along the wing out of that tip: -d for psi > 0, d for psi < 0."""
    pos = np.asarray(pos_cam_m, dtype=np.float64)
    sun = np.asarray(sun_cam, dtype=np.float64)
    up = np.asarray(up_cam, dtype=np.float64)
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(sun)) and np.all(np.isfinite(up))):
        return None
    if not (math.isfinite(yaw_rel_los_rad) and abs(yaw_rel_los_rad) >= min_yaw_rad):
        return None
    n_up, n_sun = float(np.linalg.norm(up)), float(np.linalg.norm(sun))
    if not (n_up > 0.0 and n_sun > 0.0):
        return None
    up = up / n_up
    u_h = pos - float(pos @ up) * up
    n_h = float(np.linalg.norm(u_h))
    if not n_h > 1e-9 * max(float(np.linalg.norm(pos)), 1e-9):
        return None  # straight overhead: the line of sight gives the wing no direction
    u_h = u_h / n_h
    d = math.cos(yaw_rel_los_rad) * np.cross(up, u_h) + math.sin(yaw_rel_los_rad) * u_h
    outward = -d if yaw_rel_los_rad > 0.0 else d
    return float(outward @ sun) / n_sun


def _rotate_about(v: FloatArray, axis: FloatArray, angle_rad: float) -> FloatArray:
    """Rodrigues rotation of v (3,) about the unit axis (3,)."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.asarray(
        v * c + np.cross(axis, v) * s + axis * float(axis @ v) * (1.0 - c), dtype=np.float64
    )


def wing_direction_cam(
    vel_cam_mps: FloatArray, up_cam: FloatArray = UP_CAM, crab_rad: float = 0.0
) -> FloatArray | None:
    """(3,) unit wing direction (towards the right wing tip seen from behind) or None when the
    velocity is too small or vertical to define one."""
    v = np.asarray(vel_cam_mps, dtype=np.float64)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        return None
    d = np.cross(v, up_cam)
    n = float(np.linalg.norm(d))
    if not n > 1e-6 * max(float(np.linalg.norm(v)), 1e-9) or not n > 1e-3:
        return None
    d = d / n
    if crab_rad != 0.0:
        d = _rotate_about(d, up_cam / float(np.linalg.norm(up_cam)), crab_rad)
    return np.asarray(d, dtype=np.float64)


def heading_correction(
    pos_cam_m: FloatArray,
    vel_cam_mps: FloatArray,
    vel_cov_m2ps2: FloatArray,
    *,
    up_cam: FloatArray = UP_CAM,
    crab_rad: float = 0.0,
    crab_sigma_rad: float = 0.0,
    min_speed_mps: float = 5.0,
    yaw_offset_rad: float = 0.0,
    chord_ratio: float = 0.0,
    chord_ratio_sigma: float = 0.0,
    blur_ratio: float = 0.0,
) -> HeadingCorrection | None:
    """The range factor g(psi) (see the module docstring) or None if the track's velocity
    cannot tell where the wing points (too slow, non-finite). yaw_offset_rad is added to psi
    (a crab estimated from the image); crab_sigma_rad is its 1-sigma; chord_ratio /
    chord_ratio_sigma: k = c_seen / b of the span model and its 1-sigma."""
    pos = np.asarray(pos_cam_m, dtype=np.float64)
    vel = np.asarray(vel_cam_mps, dtype=np.float64)
    cov = np.asarray(vel_cov_m2ps2, dtype=np.float64)
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel)) and np.all(np.isfinite(cov))):
        return None
    speed = float(np.linalg.norm(vel))
    r = float(np.linalg.norm(pos))
    if not (speed >= min_speed_mps and r > 0.0):
        return None
    d = wing_direction_cam(vel, up_cam, crab_rad)
    if d is None:
        return None
    u = pos / r
    if not math.isfinite(yaw_offset_rad):
        return None
    psi = math.asin(float(np.clip(d @ u, -1.0, 1.0))) + yaw_offset_rad
    k = chord_ratio if math.isfinite(chord_ratio) and chord_ratio > 0.0 else 0.0
    sk = chord_ratio_sigma if math.isfinite(chord_ratio_sigma) and chord_ratio_sigma > 0 else 0.0
    r0 = blur_ratio if math.isfinite(blur_ratio) and blur_ratio > 0.0 else 0.0
    factor = max(span_factor(psi, k, r0), 0.0)
    # Direction of the velocity: its cross-velocity spread over the speed (radians).
    vhat = vel / speed
    cross_var = float(np.trace(cov) - vhat @ cov @ vhat)
    sigma_psi = math.sqrt(max(cross_var, 0.0) / 2.0) / speed
    sigma_psi = math.hypot(sigma_psi, crab_sigma_rad)
    return HeadingCorrection(factor, psi, span_factor_sigma(psi, sigma_psi, k, sk, r0))


def compensate_fix(fix: CameraFix, corr: HeadingCorrection, *, add_sigma: bool = True) -> CameraFix:
    """The fix with its range multiplied by corr.factor and (add_sigma) the factor's
    uncertainty added along the line of sight (covariance (3, 3) stays symmetric positive
    definite). The approach filter passes add_sigma=False: the factor's error is systematic
    over seconds, white measurement noise would let the filter average it away; the chain
    reports it as a range floor instead."""
    c = corr.factor
    if not (math.isfinite(c) and c > 0.0):
        return fix
    r = fix.range_m * c
    u = fix.pos_cam_m / float(np.linalg.norm(fix.pos_cam_m))
    extra_sigma = corr.sigma_factor if add_sigma and math.isfinite(corr.sigma_factor) else 0.0
    sigma_r = math.hypot(fix.sigma_range_m * c, fix.range_m * extra_sigma)
    extra = sigma_r**2 - (fix.sigma_range_m * c) ** 2
    cov = fix.cov_cam_m2 * c * c + extra * np.outer(u, u)
    return CameraFix(
        t_s=fix.t_s,
        pos_cam_m=np.asarray(fix.pos_cam_m * c, dtype=np.float64),
        cov_cam_m2=np.asarray(0.5 * (cov + cov.T), dtype=np.float64),
        range_m=float(r),
        sigma_range_m=float(sigma_r),
    )


@dataclass(frozen=True, slots=True)
class ImageYaw:
    """Yaw of the wing to the plane perpendicular to the line of sight, seen in the image.

    yaw_rel_los_rad: psi (same sign as HeadingCorrection's); sigma_rad: its 1-sigma;
    offset_px: the fin top's offset from the tip midpoint along the wing line; n_px: pixels
    that located it."""

    yaw_rel_los_rad: float
    sigma_rad: float
    offset_px: float
    n_px: int


def yaw_from_fin(  # noqa: PLR0917 - the image patch and the aircraft's geometry
    diff: npt.NDArray[np.floating[Any]],
    origin_xy: tuple[int, int],
    tips_uv: FloatArray,
    noise_sigma: float,
    wingspan_m: float,
    fin_arm_m: float,
    k_sigma: float = 4.0,
    tip_chord_seen_m: float = 0.0,
    contrast_frac: float = FIN_CONTRAST_FRAC,
    range_m: float | None = None,
) -> ImageYaw | None:
    """psi from where the fin stands between the wing tips (issue 4's image cue to a crab).

    Nearly head-on, the top of the fin, fin_arm_m behind the wing tips, appears offset from
    the tip midpoint along the wing line by fin_arm sin(psi) (q = offset / span, signed)
    while the measured span is b cos(psi) + c_seen |sin(psi)| (the span model of the module
    docstring, c_seen = tip_chord_seen_m), so

        tan(psi) = q b / (fin_arm - |q| c_seen)

    (measured along the wing line in the image, so bank largely cancels); with range_m (the
    distance to the tips' midpoint) the perspective is solved exactly instead
    (fin_offset_ratio): the fin top stands fin_arm farther than the tips and the near tip
    looks longer, which makes the formula above read 0.4-0.8 deg low at 150-300 m in a
    17 deg crab. The fin is the
    narrow peak of the silhouette's height profile above the wing line (pixels of |diff|
    above k sigma and above contrast_frac of the wing's own contrast, the 90th percentile of
    |diff| along the wing line: faint residue of clouds drifting behind the aircraft is
    not part of it; in the connected components that lie on the wing line, within 0.3 span
    of the midpoint): the column of greatest prominence over the profile 6 % of the span to
    either side (a prop disc or canopy is a broad dome), up to FIN_MAX_HEIGHT_FRAC of the
    span above the wing line: a peak whose column reaches that, or the patch's top edge,
    goes on above the aircraft and is no fin (None).
    diff: (h, w) difference image (frame - background), origin_xy its top-left pixel;
    tips_uv: (2, 2) pixel tips. None when the silhouette does not show a fin.
    """
    d = np.asarray(diff, dtype=np.float64)
    tips = np.asarray(tips_uv, dtype=np.float64)
    if d.ndim != 2 or tips.shape != (2, 2) or not np.all(np.isfinite(tips)):
        return None
    if not (noise_sigma > 0 and wingspan_m > 0 and fin_arm_m > 0):
        return None
    vec = tips[1] - tips[0]
    span = float(np.linalg.norm(vec))
    if not span >= FIN_MIN_SPAN_PX:
        return None  # a fin of a few pixels: its offset moves 0.3 px per degree at 40 px
    e = vec / span
    up = np.array([e[1], -e[0]])
    if up[1] > 0:
        up = -up
    mid = 0.5 * (tips[0] + tips[1]) - np.asarray(origin_xy, dtype=np.float64)
    thr = _fin_threshold(d, mid, e, up, span, k_sigma * noise_sigma, contrast_frac)
    mask = (np.abs(d) > thr).astype(np.uint8)
    n_lab, labels = cv2.connectedComponents(mask, connectivity=8)
    vs, us = np.nonzero(mask)
    if len(us) < 3 or n_lab < 2:
        return None
    rel = np.column_stack([us, vs]).astype(np.float64) - mid
    s = rel @ e
    h = rel @ up
    # Only the aircraft: the components that lie on the wing line (noise and clouds do not).
    on_wing = (np.abs(h) < max(2.0, 0.02 * span)) & (np.abs(s) < 0.45 * span)
    lab = labels[vs, us]
    wing_labels = np.unique(lab[on_wing])
    if len(wing_labels) == 0:
        return None
    ours = np.isin(lab, wing_labels)
    s, h = s[ours], h[ours]
    ceiling = FIN_MAX_HEIGHT_FRAC * span
    inside = (np.abs(s) < 0.3 * span) & (h > -0.1 * span)
    keep = inside & (h < ceiling)
    if int(keep.sum()) < 3:
        return None
    # Height profile of the silhouette along the wing line, 1 px bins.
    n_bins = int(0.6 * span) + 1
    idx = np.clip(np.floor(s[keep] + 0.3 * span).astype(int), 0, n_bins - 1)
    prof = np.full(n_bins, -0.1 * span)
    np.maximum.at(prof, idx, h[keep])
    # The fin is a narrow peak: its prominence over the profile w to either side.
    w = max(2, round(0.06 * span))
    pad = np.concatenate([np.full(w, prof[0]), prof, np.full(w, prof[-1])])
    prom = prof - 0.5 * (pad[:n_bins] + pad[2 * w :])
    j = int(np.argmax(prom))
    if not (prom[j] > max(0.03 * span, 1.5) and prof[j] > 0.05 * span):
        return None
    # The peak's column must end below the window's top (FIN_MAX_HEIGHT_FRAC), and below
    # the patch's own top edge: else it is not known to end there, and is no fin.
    s_j = j + 0.5 - 0.3 * span
    col = inside & (np.abs(s - s_j) <= 1.5)
    # h of the patch's top row (v = 0) above the peak: mid + s_j e + h up has v = 0.
    edge_h = (mid[1] + s_j * e[1]) / -up[1] if up[1] < 0.0 else math.inf
    if np.any(h[col] >= min(ceiling, edge_h - 1.0)):
        return None
    lo, hi = max(0, j - w), min(n_bins, j + w + 1)
    near = np.arange(lo, hi)
    top = near[prof[lo:hi] > prof[j] - max(0.02 * span, 1.0)]
    n = len(top)
    offset = float(np.mean(top)) - 0.3 * span + 0.5
    sigma_off = math.hypot(0.5, float(np.std(top)) / math.sqrt(n))
    q = offset / span
    c_seen = max(tip_chord_seen_m, 0.0)
    lever = fin_arm_m - abs(q) * c_seen
    if not lever > 0.5 * fin_arm_m:
        return None
    tan_psi = q * wingspan_m / lever
    if not abs(tan_psi) < 1.0:
        return None
    psi = math.atan(tan_psi)
    sigma = (sigma_off / span) * (wingspan_m / lever) * math.cos(psi) ** 2
    if range_m is not None and math.isfinite(range_m) and range_m > 4.0 * wingspan_m:
        exact = _solve_fin_yaw(q, range_m, wingspan_m, fin_arm_m, c_seen)
        if exact is None:
            return None
        psi = exact
    if not abs(psi) <= FIN_MAX_YAW_RAD:
        return None
    return ImageYaw(psi, sigma, offset, n)


def fin_offset_ratio(
    psi_rad: float, range_m: float, wingspan_m: float, fin_arm_m: float, chord_seen_m: float
) -> float:
    """q(psi): the fin top's offset from the measured tips' midpoint over the measured span,
    by exact pinhole projection of an aircraft at range_m on the optical axis, yawed by psi
    (+ = the image-right tip nearer): its outer tip corners c_seen / 2 along the chord beyond
    the mid-chord tips, the fin top fin_arm behind them. Odd in psi."""
    a = abs(psi_rad)
    s, c = math.sin(a), math.cos(a)
    hb, hc = 0.5 * wingspan_m, 0.5 * chord_seen_m
    u_r = (hb * c + hc * s) / (range_m - hb * s + hc * c)
    u_l = -(hb * c + hc * s) / (range_m + hb * s - hc * c)
    u_f = fin_arm_m * s / (range_m + fin_arm_m * c)
    q = (u_f - 0.5 * (u_r + u_l)) / (u_r - u_l)
    return q if psi_rad >= 0.0 else -q


def _solve_fin_yaw(
    q: float, range_m: float, wingspan_m: float, fin_arm_m: float, chord_seen_m: float
) -> float | None:
    """psi with fin_offset_ratio(psi) = q (bisection on [0, 1.2] rad; q is monotonic there
    for an aircraft a few spans away), or None when q is out of reach."""
    lo, hi = 0.0, 1.2
    target = abs(q)
    if not fin_offset_ratio(hi, range_m, wingspan_m, fin_arm_m, chord_seen_m) > target:
        return None
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if fin_offset_ratio(mid, range_m, wingspan_m, fin_arm_m, chord_seen_m) < target:
            lo = mid
        else:
            hi = mid
    psi = 0.5 * (lo + hi)
    return psi if q >= 0.0 else -psi


def _fin_threshold(  # noqa: PLR0917 - the patch and the wing line's frame
    d: FloatArray,
    mid: FloatArray,
    e: FloatArray,
    up: FloatArray,
    span: float,
    floor: float,
    contrast_frac: float,
) -> float:
    """The silhouette threshold of yaw_from_fin: floor (k sigma of the noise), raised to
    contrast_frac of the 90th percentile of |diff| within max(1.5 px, 2 % span) of the wing
    line between 0.4 span either side of the midpoint (the wing's own contrast)."""
    if not contrast_frac > 0.0:
        return floor
    h, w = d.shape
    x0, x1 = max(0, int(mid[0] - 0.45 * span)), min(w, int(mid[0] + 0.45 * span) + 1)
    y0, y1 = max(0, int(mid[1] - 0.3 * span)), min(h, int(mid[1] + 0.3 * span) + 1)
    if x1 <= x0 or y1 <= y0:
        return floor
    vv, uu = np.mgrid[y0:y1, x0:x1]
    ru, rv = uu - mid[0], vv - mid[1]
    s = ru * e[0] + rv * e[1]
    t = ru * up[0] + rv * up[1]
    band = (np.abs(t) <= max(1.5, 0.02 * span)) & (np.abs(s) < 0.4 * span)
    if not band.any():
        return floor
    ref = float(np.percentile(np.abs(d[y0:y1, x0:x1][band]), 90.0))
    return max(floor, contrast_frac * ref)
