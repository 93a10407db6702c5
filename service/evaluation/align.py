"""Put the track and the truth on common samples.

- Per-frame truth CSV: joined to the track on `frame` (frames the tracker did not output are
  left out, not counted as misses).
- GPS (CSV or tlog): each fix (lat, lon, height) goes through the surveyed camera pose into
  the camera frame (calibration.station.geodetic_to_camera, pymap3d), then each axis is
  interpolated linearly in time to the image timestamps (paper B section 3.1: "GPS time-aligned
  to image time by 1-D linear interpolation"). The receiver clock is offset from the image
  clock: t_gps = t_image + clock_offset_s. Image times outside the GPS log get no truth.

Clock-offset estimate: for a trial offset d, compare each valid track position p_i with the
interpolated GPS position g_i(d). A wingspan-range error is mostly a scale error, so a common
scale s is fitted in closed form, s = sum(w g.p) / sum(w g.g) with w = 1 / |g|^2, clipped to
SCALE_BOUNDS (0.8..1.25) and refitted on the inliers, and the cost is the mean of the
truncated quadratic min(|p - s g|^2 / |g|^2, 0.1^2), so wild points (a tracker locked on
something else) cost a constant instead of pulling the estimate. A coarse grid over every
offset that overlaps at least half of the track is refined on a fine grid and by a parabola
through the three best points. With few valid points over a short range span, offset and
scale trade off (30 m/s x 1 s = 30 m of range): give --clock-offset when it is known.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from calibration.camera_file import CameraIntrinsics
from calibration.station import Station, geodetic_to_camera
from service.errors import InputError
from service.evaluation.inputs import FrameTruth, GpsTruth, Track
from service.evaluation.tables import Matched
from service.geometry.pinhole import project_points

FloatArray = npt.NDArray[np.float64]

MIN_OVERLAP = 0.5
OUTLIER_REL = 0.1  # residuals above 10 % of range count as wild (truncated cost)
COARSE_STEP_S = 0.25
FINE_STEP_S = 0.01
# a wingspan range is off by a scale of at most this much (heading error, wrong span); a
# free scale would let a wrong offset fit a shrunken copy of the path
SCALE_BOUNDS = (0.8, 1.25)


@dataclass(frozen=True, slots=True)
class OffsetEstimate:
    clock_offset_s: float
    range_scale: float
    cost: float
    n_used: int


def match_frames(track: Track, truth: FrameTruth) -> Matched:
    """Inner join on frame number (the truth's time and position; the track's estimate)."""
    t_idx = {int(f): i for i, f in enumerate(truth.frame)}
    pairs = [(i, t_idx[int(f)]) for i, f in enumerate(track.frame) if int(f) in t_idx]
    if not pairs:
        raise InputError(
            "no frame of the track CSV appears in the truth CSV: are they from the same run?"
        )
    it = np.array([p[0] for p in pairs])
    iu = np.array([p[1] for p in pairs])
    return Matched(
        t_s=truth.t_s[iu],
        pos_true_m=truth.pos_m[iu],
        pos_track_m=track.pos_m[it],
        range_true_m=truth.range_m[iu],
        range_track_m=track.range_m[it],
        visible=truth.visible[iu],
        detected=track.valid[it],
        protection_level_m=None if track.protection_level_m is None
        else track.protection_level_m[it],
        sigma_range_m=None if track.sigma_range_m is None else track.sigma_range_m[it],
    )  # fmt: skip


def interpolate_positions(
    t_query: FloatArray, t_src: FloatArray, pos_src: FloatArray
) -> FloatArray:
    """(M,) query times, (N,) increasing source times, (N, 3) -> (M, 3); NaN outside."""
    out = np.column_stack([np.interp(t_query, t_src, pos_src[:, k]) for k in range(3)])
    outside = (t_query < t_src[0]) | (t_query > t_src[-1])
    out[outside] = np.nan
    return out


def gps_in_camera(gps: GpsTruth, station: Station) -> FloatArray:
    """(N, 3) camera-frame positions of the GPS fixes (MSL heights get the geoid added)."""
    lla = gps.lla.copy()
    if gps.height_is_msl:
        lla[:, 2] += station.geoid_separation_m
    return geodetic_to_camera(station, lla)


def match_gps(
    track: Track,
    gps_t_s: FloatArray,
    gps_pos_cam_m: FloatArray,
    clock_offset_s: float,
    camera: CameraIntrinsics | None = None,
) -> Matched:
    """Truth at each track time: GPS interpolated at t_image + clock_offset_s.

    visible: truth known there, in front of the camera and, with `camera`, projecting inside
    the image (without a camera file every covered frame in front counts as visible).
    """
    true = interpolate_positions(track.t_s + clock_offset_s, gps_t_s, gps_pos_cam_m)
    known = np.all(np.isfinite(true), axis=1)
    vis = known & (np.where(known, true[:, 2], -1.0) > 0)
    if camera is not None and vis.any():
        uv = project_points(camera, true[vis])
        w, h = camera.image_size_wh
        inside = np.all((uv >= 0) & (uv <= [w - 1, h - 1]), axis=1)
        vis[np.flatnonzero(vis)[~inside]] = False
    if not known.any():
        raise InputError(
            f"the GPS log ({gps_t_s[0]:.1f}..{gps_t_s[-1]:.1f} s) does not cover the track "
            f"({track.t_s[0]:.1f}..{track.t_s[-1]:.1f} s) with clock offset "
            f"{clock_offset_s:+.3f} s"
        )
    return Matched(
        t_s=track.t_s[known],
        pos_true_m=true[known],
        pos_track_m=track.pos_m[known],
        range_true_m=np.linalg.norm(true[known], axis=1),
        range_track_m=track.range_m[known],
        visible=vis[known],
        detected=track.valid[known],
        protection_level_m=None if track.protection_level_m is None
        else track.protection_level_m[known],
        sigma_range_m=None if track.sigma_range_m is None else track.sigma_range_m[known],
    )  # fmt: skip


def _offset_cost(
    d: float, t: FloatArray, p: FloatArray, gt: FloatArray, gp: FloatArray
) -> tuple[float, float, int]:
    g = interpolate_positions(t + d, gt, gp)
    ok = np.all(np.isfinite(g), axis=1)
    if ok.sum() < max(3, MIN_OVERLAP * len(t)):
        return math.inf, math.nan, int(ok.sum())
    g, pp = g[ok], p[ok]
    w = 1.0 / np.maximum(np.sum(g * g, axis=1), 1e-6)
    inl = np.ones(len(g), bool)
    for _ in range(3):  # scale from the inliers, then re-select them
        gi, pi, wi = g[inl], pp[inl], w[inl]
        s = float(np.sum(wi * np.sum(gi * pi, axis=1)) / np.sum(wi * np.sum(gi * gi, axis=1)))
        s = min(max(s, SCALE_BOUNDS[0]), SCALE_BOUNDS[1])
        e2 = np.sum((pp - s * g) ** 2, axis=1) * w  # squared relative residual
        new = e2 < OUTLIER_REL**2
        if new.sum() < 3 or np.array_equal(new, inl):
            break
        inl = new
    # truncated quadratic: a wild point costs at most OUTLIER_REL^2
    return float(np.mean(np.minimum(e2, OUTLIER_REL**2))), s, len(e2)


def estimate_clock_offset(
    track: Track, gps_t_s: FloatArray, gps_pos_cam_m: FloatArray
) -> OffsetEstimate:
    """The clock offset (t_gps - t_image) that best aligns the track with the GPS."""
    v = track.valid
    if v.sum() < 10:
        raise InputError(
            f"cannot estimate the clock offset from {int(v.sum())} valid track points "
            "(need >= 10); give --clock-offset"
        )
    t, p = track.t_s[v], track.pos_m[v]
    span = float(t.max() - t.min())
    if gps_t_s[-1] - gps_t_s[0] < MIN_OVERLAP * span:
        raise InputError(
            f"the GPS log ({gps_t_s[-1] - gps_t_s[0]:.1f} s) is shorter than half the track "
            f"({span:.1f} s): cannot estimate the clock offset; give --clock-offset"
        )
    # every offset at which at least half of the track's time span has GPS truth
    lo = gps_t_s[0] - t.max() + span * MIN_OVERLAP
    hi = gps_t_s[-1] - t.min() - span * MIN_OVERLAP
    grid = np.arange(lo, hi + COARSE_STEP_S, COARSE_STEP_S)
    costs = [_offset_cost(float(d), t, p, gps_t_s, gps_pos_cam_m)[0] for d in grid]
    best = float(grid[int(np.argmin(costs))])
    fine = np.arange(best - 2 * COARSE_STEP_S, best + 2 * COARSE_STEP_S + 1e-9, FINE_STEP_S)
    fc = np.array([_offset_cost(float(d), t, p, gps_t_s, gps_pos_cam_m)[0] for d in fine])
    if not np.isfinite(fc).any():
        raise InputError("no clock offset aligns the track with the GPS log")
    k = int(np.argmin(fc))
    d = float(fine[k])
    if 0 < k < len(fine) - 1 and np.all(np.isfinite(fc[k - 1 : k + 2])):
        c0, c1, c2 = fc[k - 1], fc[k], fc[k + 1]
        den = c0 - 2 * c1 + c2
        if den > 0:
            d += 0.5 * FINE_STEP_S * float(c0 - c2) / float(den)
    cost, s, n = _offset_cost(d, t, p, gps_t_s, gps_pos_cam_m)
    return OffsetEstimate(d, s, cost, n)
