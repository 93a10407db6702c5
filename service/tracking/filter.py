"""The approach filter: an EKF over time for monocular wingspan ranging (issue 4).

State: camera-frame position and velocity x = [px, py, pz, vx, vy, vz] (m, m/s), P (6, 6),
so the pipeline and every consumer read it like `CvTracker`'s. The measurement is not the
Cartesian fix but what the camera really measures, in coordinates where its noise is
Gaussian and does not grow with range:

    z = h(x) = [px / pz, py / pz, 1 / |p|]     (two image-plane bearings, inverse range)

Paper B's range R = b / (2 tan(theta / 2)) (eq. (8) in SEEDS.md's digest) makes 1 / R linear
in the subtended angle, so span noise maps to a constant sigma_rho = sigma_R / R^2 (the
"range noise proportional to R^2" of paper B section 3.3) and the update is unbiased at long
range, where a Cartesian update on R itself would be skewed by 1 / span. The measurement
covariance is the fix covariance carried through the Jacobian of h (first order).

Process model fitted to an aircraft on approach: nearly constant velocity with white
acceleration, small along the line of sight (speed is held on final) and larger across it
(turbulence and pilot corrections move the path sideways and up and down), see
`process_noise`. Time comes from timestamps only.

Track management: searching (no track) -> tentative (first fix) -> confirmed after
`confirm_hits` consecutive gated fixes -> coasting on the first frame without a gated fix
(invalid at once) -> lost after `max_coast_s` (kept `lost_keep_s` so a fix near its
prediction re-acquires it with its velocity) -> dropped. A fix whose squared Mahalanobis
distance exceeds `gate_chi2` is rejected; `max_rejects` rejections in a row restart the track
on the new fixes. A fix identical to the previous one (a frozen frame) or one that does not
advance the clock is treated as no fix.

Heading compensation (service.tracking.heading) scales each fix by the span model's
g(psi) = cos(psi) + k |sin(psi)| before the update. psi is the yaw the track's velocity
implies (the wing perpendicular to the path; before confirmation the aircraft is taken to
fly along the line of sight) plus the crab the image shows: the median of the last
crab_window_s of (image yaw - velocity-implied yaw), so a fin cue that is off now and then
does not move it, applied only beyond crab_deadband_rad (near zero yaw the fin stands behind
the fuselage and its cue is biased by a few degrees; g is flat there). The factor's 1-sigma
(yaw, crab estimate, bias allowance, tip chord) is added to each fix's range sigma, and
kept as heading_sigma_frac for the reported range floor (it does not average out over
frames). Without it in the fixes (session 3, measured) the departure's < 300 m range RMSE
went 0.16 -> 7.2 m with one wild valid row, and the approach's 300-800 m 1.11 -> 1.34 %.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from service.tracking.heading import UP_CAM, compensate_fix, heading_correction, span_factor
from service.tracking.kalman import FloatArray, transition
from service.tracking.output import CameraFix, TrackOutput, TrackStatus
from service.tracking.tracker import CHI2_3DOF_999, Prediction, TrackState


@dataclass(frozen=True, slots=True)
class FilterTrack(TrackState):
    """TrackState plus what the approach filter and the integrity monitor need.

    streak: consecutive gated fixes; started_t_s: when this track began (one id per track,
    the smoother's segment key); last_fix_pos_m: (3,) previous fix position (frozen-frame
    test); nis_avg: exponentially averaged normalised innovation squared (3 = consistent);
    lost_since_s: when it went lost (None otherwise); yaw_rel_los_rad: the heading
    correction's yaw last applied (None = not applied); heading_factor: its g(psi);
    heading_sigma_frac: the 1-sigma of g over g (a relative range error that does not
    average out); crab_obs: the recent image crabs (t_s, image yaw - velocity-implied yaw,
    1-sigma), rad; crab_rad / crab_sigma_rad: their robust estimate (median) and its
    1-sigma, None = not measured; crab_applied_rad: the crab last applied to a fix (0 =
    none); geo_from_track: whether the velocity-implied yaw geo_yaw_rad came
    from the track's velocity (else the line of sight was assumed), since
    from_track_since_s; rescaled_by: the factor this update re-scaled the state by before
    taking its fix (the applied crab moved, `_rescale`; 1 otherwise), which the offline
    smoother applies to the earlier states too (at_final_scale).
    """

    streak: int = 0
    started_t_s: float = 0.0
    last_fix_pos_m: FloatArray | None = None
    nis_avg: float = 3.0
    lost_since_s: float | None = None
    yaw_rel_los_rad: float | None = None
    heading_factor: float = 1.0
    n_updates: int = 0
    heading_sigma_frac: float = 0.0
    crab_applied_rad: float = 0.0
    crab_obs: tuple[tuple[float, float, float], ...] = ()
    crab_rad: float = 0.0
    crab_sigma_rad: float | None = None
    geo_from_track: bool = False
    geo_yaw_rad: float | None = None
    from_track_since_s: float | None = None
    rescaled_by: float = 1.0


# The track's velocity defines the wing's direction once it is this fast and this certain.
MIN_HEADING_SPEED_MPS = 5.0
MAX_HEADING_VEL_SIGMA_MPS = 5.0
# ... and its direction known this well (a young track's velocity would turn the wing by
# tens of degrees; until then the aircraft is taken to fly along the line of sight).
MAX_HEADING_DIR_SIGMA_RAD = 0.035
# Speed assumed for a track whose velocity is not yet known (only its direction matters).
APPROACH_SPEED_MPS = 30.0
# Fixes farther than this are not an aircraft on approach (and would overflow squares).
MAX_RANGE_M = 1e6
# Most image crabs kept (2 s at 30 fps); 1.2533: the median's standard error over the mean's.
MAX_CRAB_OBS = 60
MEDIAN_EFFICIENCY = 1.2533


def measurement(pos_cam_m: FloatArray) -> FloatArray:
    """h(p) = [px / pz, py / pz, 1 / |p|] (3,)."""
    px, py, pz = (float(v) for v in pos_cam_m)
    return np.array([px / pz, py / pz, 1.0 / math.sqrt(px * px + py * py + pz * pz)])


def measurement_jacobian(pos_cam_m: FloatArray) -> FloatArray:
    """dh/dp (3, 3) at p (pz > 0)."""
    px, py, pz = (float(v) for v in pos_cam_m)
    r = math.sqrt(px * px + py * py + pz * pz)
    r3 = r**3
    return np.array(
        [
            [1.0 / pz, 0.0, -px / pz**2],
            [0.0, 1.0 / pz, -py / pz**2],
            [-px / r3, -py / r3, -pz / r3],
        ]
    )


def process_noise(
    dt_s: float, pos_cam_m: FloatArray, q_along_m2ps3: float, q_cross_m2ps3: float
) -> FloatArray:
    """(6, 6) white-acceleration noise, PSD q_along along the line of sight, q_cross across.

    Blocks [[dt^3/3 A, dt^2/2 A], [dt^2/2 A, dt A]] with A = q_along uu' + q_cross (I - uu').
    """
    p = np.asarray(pos_cam_m, dtype=np.float64)
    n = float(np.linalg.norm(p))
    u = p / n if n > 0 else np.array([0.0, 0.0, 1.0])
    uu = np.outer(u, u)
    a = q_along_m2ps3 * uu + q_cross_m2ps3 * (np.eye(3) - uu)
    q = np.zeros((6, 6))
    q[:3, :3] = a * dt_s**3 / 3.0
    q[:3, 3:] = a * dt_s**2 / 2.0
    q[3:, :3] = a * dt_s**2 / 2.0
    q[3:, 3:] = a * dt_s
    return q


def _direction_sigma_rad(vel_mps: FloatArray, vel_cov_m2ps2: FloatArray) -> float:
    """1-sigma of the velocity's direction: the cross-velocity spread over the speed, rad."""
    speed = float(np.linalg.norm(vel_mps))
    if not speed > 0.0:
        return math.inf
    vhat = vel_mps / speed
    cross_var = float(np.trace(vel_cov_m2ps2) - vhat @ vel_cov_m2ps2 @ vhat)
    return math.sqrt(max(cross_var, 0.0) / 2.0) / speed


def _finite_fix(fix: CameraFix | None) -> CameraFix | None:
    """The fix if it is usable (finite, in front of the camera, positive range and sigma)."""
    if fix is None:
        return None
    p, c = np.asarray(fix.pos_cam_m), np.asarray(fix.cov_cam_m2)
    if p.shape != (3,) or c.shape != (3, 3):
        return None
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(c))):
        return None
    if not (p[2] > 1.0 and math.isfinite(fix.range_m) and 0.0 < fix.range_m < MAX_RANGE_M):
        return None
    if not float(np.max(np.abs(p))) < MAX_RANGE_M:
        return None
    if not (math.isfinite(fix.sigma_range_m) and fix.sigma_range_m > 0.0):
        return None
    if fix.sigma_range_m > 10.0 * fix.range_m:
        return None  # sub-pixel span: carries no range information
    return fix


@dataclass(frozen=True, slots=True)
class ApproachFilter:
    """The issue-4 track stage (implements `TrackStage`).

    q_along_m2ps3 / q_cross_m2ps3: acceleration PSD along / across the line of sight;
    init_vel_sigma_mps: velocity 1-sigma of a new track; confirm_hits: consecutive gated
    fixes to confirm; reconfirm_hits: after coasting; max_coast_s: coasting time before
    lost; lost_keep_s: how long a lost track is kept for re-acquisition; tentative_misses:
    frames without a fix that drop a tentative track; gate_chi2: gate on the squared
    Mahalanobis distance (3 dof); max_rejects: consecutive rejected fixes that restart the
    track; meas_sigma_scale: multiplies the fix's 1-sigma (vision's sigma calibration);
    heading: apply the heading correction; crab_rad / crab_sigma_rad: assumed crab and its
    allowance; nis_alpha: weight of the newest NIS in its running average; crab_window_s /
    crab_min_obs: the image crab is the median of the image crabs of the last crab_window_s,
    used from crab_min_obs of them, and applied only once crab_min_trusted_obs of them were
    taken with the velocity known (or carried over from a track that knew it: near zero yaw
    the fin cue reads a few degrees off and a re-basing of the line-of-sight readings onto
    the velocity can push that past the deadband for a moment); crab_bias_sigma_rad:
    systematic error of the fin cue allowed for (measured -0.4 to +0.3 deg on the
    simulator's 10 and 20 deg crabs within 300 m, up to 0.8 deg in crab 0);
    crab_deadband_rad: an image-estimated crab smaller than this is not applied (then it
    counts, with its 1-sigma, as an allowance).
    """

    q_along_m2ps3: float = 0.05
    q_cross_m2ps3: float = 2.0
    init_vel_sigma_mps: float = 60.0
    confirm_hits: int = 5
    reconfirm_hits: int = 1
    max_coast_s: float = 1.0
    lost_keep_s: float = 4.0
    tentative_misses: int = 3
    gate_chi2: float = CHI2_3DOF_999
    max_rejects: int = 5
    meas_sigma_scale: float = 1.0
    heading: bool = True
    crab_rad: float = 0.0
    crab_sigma_rad: float = 0.0
    nis_alpha: float = 0.05
    crab_window_s: float = 1.5
    crab_min_obs: int = 5
    crab_min_trusted_obs: int = 30
    crab_bias_sigma_rad: float = 0.017
    crab_deadband_rad: float = 0.1
    up_cam: tuple[float, float, float] = (float(UP_CAM[0]), float(UP_CAM[1]), float(UP_CAM[2]))

    # -- TrackStage -------------------------------------------------------------------------

    def predict(self, track: TrackState, t_s: float) -> Prediction:
        x, p = self._predict(track, t_s)
        return Prediction(x[:3].copy(), p[:3, :3].copy())

    def advance(
        self, track: TrackState | None, fix: CameraFix | None, t_s: float
    ) -> TrackState | None:
        """The track at t_s given this frame's fix (None = nothing measured)."""
        fix = _finite_fix(fix)
        if not math.isfinite(t_s):
            return track
        if track is None:
            return None if fix is None else self.start(fix, t_s)
        ft = track if isinstance(track, FilterTrack) else self._adopt(track)
        if t_s - ft.t_s > self.max_coast_s + self.lost_keep_s:
            # Nothing heard for longer than a lost track is kept: it is gone.
            return None if fix is None else self.start(fix, t_s)
        if t_s <= ft.t_s or (
            fix is not None
            and ft.last_fix_pos_m is not None
            and np.array_equal(fix.pos_cam_m, ft.last_fix_pos_m)
        ):
            # The clock did not advance or the frame repeats the last one: nothing new seen.
            fix = None
        x, p = self._predict(ft, t_s)
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(p)) and x[2] > 1.0):
            return None if fix is None else self.start(fix, t_s)
        if fix is not None:
            updated = self._try_update(ft, x, p, fix, t_s)
            if updated is not None:
                return updated
            if ft.status in (TrackStatus.TENTATIVE, TrackStatus.LOST) or (
                ft.rejected_in_row + 1 >= self.max_rejects
            ):
                # The same aircraft (its fixes stopped fitting the track): its crab, a
                # property of the wind, carries over to the new track, if the old one had
                # seen it on an approach (with a known velocity).
                return self.start(fix, t_s, prior=ft if ft.geo_from_track else None)
        return self._miss(ft, x, p, t_s, rejected=fix is not None)

    # -- pieces -----------------------------------------------------------------------------

    def start(self, fix: CameraFix, t_s: float, prior: FilterTrack | None = None) -> FilterTrack:
        """A tentative track on one (heading-corrected) fix, at rest with a wide velocity
        prior; prior: the track it replaces, whose recent image crabs it keeps."""
        x = np.concatenate([fix.pos_cam_m, np.zeros(3)])
        p = np.zeros((6, 6))
        p[:3, :3] = fix.cov_cam_m2 * self.meas_sigma_scale**2
        p[3:, 3:] = np.eye(3) * self.init_vel_sigma_mps**2
        bare = FilterTrack(x, p, t_s, TrackStatus.TENTATIVE, 1, 0, t_s, 0, started_t_s=t_s)
        if prior is not None:
            bare = replace(
                bare, crab_obs=prior.crab_obs, geo_from_track=prior.geo_from_track,
                geo_yaw_rad=prior.geo_yaw_rad,
            )  # fmt: skip
        fixc, yaw, factor, extra = self._compensated(bare, x, p, fix, t_s)
        x[:3] = fixc.pos_cam_m
        p[:3, :3] = fixc.cov_cam_m2 * self.meas_sigma_scale**2
        status = TrackStatus.CONFIRMED if self.confirm_hits <= 1 else TrackStatus.TENTATIVE
        return FilterTrack(
            x, p, t_s, status, 1, 0, t_s, 0,
            streak=1, started_t_s=t_s, last_fix_pos_m=fix.pos_cam_m.copy(), n_updates=1,
            yaw_rel_los_rad=yaw, heading_factor=factor, **extra,
        )  # fmt: skip

    def _adopt(self, track: TrackState) -> FilterTrack:
        return FilterTrack(
            track.x, track.p, track.t_s, track.status, track.hits, track.misses,
            track.last_fix_t_s, track.rejected_in_row, streak=track.hits,
            started_t_s=track.t_s,
        )  # fmt: skip

    def _predict(self, track: TrackState, t_s: float) -> tuple[FloatArray, FloatArray]:
        dt = max(0.0, t_s - track.t_s)
        f = transition(dt)
        q = process_noise(dt, track.x[:3], self.q_along_m2ps3, self.q_cross_m2ps3)
        return f @ track.x, f @ track.p @ f.T + q

    def _crab(
        self, ft: FilterTrack, fix: CameraFix, geo: float | None, from_track: bool, t_s: float
    ) -> tuple[tuple[tuple[float, float, float], ...], float, float | None]:
        """(recent image crabs, their median, its 1-sigma or None) after this fix.

        An image crab is the fix's image yaw minus the velocity-implied yaw geo: in a steady
        crab it stays put while the line of sight turns. The observations restart when the
        velocity source changes (geo's meaning changes with it)."""
        obs = ft.crab_obs
        if ft.geo_from_track != from_track:
            # The velocity source changed: re-base the stored crabs on the new geo.
            if geo is None or ft.geo_yaw_rad is None:
                obs = ()
            else:
                shift = ft.geo_yaw_rad - geo
                obs = tuple((t, c + shift, si) for t, c, si in obs)
        yi, si = fix.yaw_img_rad, fix.sigma_yaw_img_rad
        if (
            geo is not None
            and yi is not None
            and si is not None
            and math.isfinite(yi)
            and math.isfinite(si)
            and si > 0.0
        ):
            obs = (*obs, (t_s, yi - geo, si))
        obs = tuple(o for o in obs if t_s - o[0] <= self.crab_window_s)[-MAX_CRAB_OBS:]
        if len(obs) < max(self.crab_min_obs, 1):
            return obs, 0.0, None
        vals = np.array([o[1] for o in obs])
        med = float(np.median(vals))
        n = len(vals)
        spread = 1.4826 * float(np.median(np.abs(vals - med)))
        sig_each = float(np.sqrt(np.mean(np.square([o[2] for o in obs]))))
        sigma = MEDIAN_EFFICIENCY * max(spread, sig_each) / math.sqrt(n)
        return obs, med, math.hypot(sigma, self.crab_bias_sigma_rad)

    def _compensated(
        self, ft: FilterTrack, x: FloatArray, p: FloatArray, fix: CameraFix, t_s: float
    ) -> tuple[CameraFix, float | None, float, dict[str, Any]]:
        """The fix corrected for the wing's angle to the line of sight, its yaw and factor,
        and the new heading fields of the track.

        Before the track is confirmed its velocity means little: the aircraft is then taken
        to fly along the line of sight (only the crab counts), so the correction does not
        jump at confirmation."""
        keep = {"crab_obs": ft.crab_obs, "crab_rad": ft.crab_rad,
                "crab_sigma_rad": ft.crab_sigma_rad, "geo_from_track": ft.geo_from_track,
                "heading_sigma_frac": ft.heading_sigma_frac,
                "crab_applied_rad": ft.crab_applied_rad, "geo_yaw_rad": ft.geo_yaw_rad,
                "from_track_since_s": ft.from_track_since_s}  # fmt: skip
        if not self.heading:
            return fix, None, 1.0, keep
        up = np.asarray(self.up_cam)
        vel, vel_cov = x[3:], p[3:, 3:]
        speed = float(np.linalg.norm(vel))
        from_track = (
            ft.status in (TrackStatus.CONFIRMED, TrackStatus.COASTING)
            and speed >= MIN_HEADING_SPEED_MPS
            and float(np.trace(vel_cov)) < 3.0 * MAX_HEADING_VEL_SIGMA_MPS**2
            and _direction_sigma_rad(vel, vel_cov) < MAX_HEADING_DIR_SIGMA_RAD
        )
        if not from_track:
            u = fix.pos_cam_m / float(np.linalg.norm(fix.pos_cam_m))
            vel, vel_cov = -APPROACH_SPEED_MPS * u, np.eye(3) * APPROACH_SPEED_MPS**2 * 0.01
        geo_c = heading_correction(fix.pos_cam_m, vel, vel_cov, up_cam=up, crab_rad=self.crab_rad)
        geo = None if geo_c is None else geo_c.yaw_rel_los_rad
        obs, crab, crab_sig = self._crab(ft, fix, geo, from_track, t_s)
        if from_track and float(vel @ fix.pos_cam_m) > 0.0:
            # Flying away (a departure): the fin stands in front of the tips, not behind
            # them, and the cue of yaw_from_fin does not hold. No image crab.
            obs, crab, crab_sig = (), 0.0, None
        offset, sig, ignored = 0.0, self.crab_sigma_rad, 0.0
        # A new track does not yet know that the aircraft approaches (the fin cue's premise):
        # its image crab waits for the velocity, unless it carries one over from the track
        # it replaced.
        since = (ft.from_track_since_s if ft.geo_from_track else t_s) if from_track else None
        n_trusted = sum(
            1 for o in obs if o[0] < ft.started_t_s or (since is not None and o[0] >= since)
        )
        trusted = n_trusted >= self.crab_min_trusted_obs
        if crab_sig is not None:
            sig = math.hypot(crab_sig, self.crab_sigma_rad)
            if abs(crab) > self.crab_deadband_rad and trusted:
                offset = crab
            else:
                # Not applied: the crab the image saw is then an error allowance (one-sided).
                ignored = crab
        corr = heading_correction(
            fix.pos_cam_m, vel, vel_cov, up_cam=up, crab_rad=self.crab_rad,
            crab_sigma_rad=sig, yaw_offset_rad=offset, chord_ratio=fix.chord_ratio,
            chord_ratio_sigma=fix.sigma_chord_ratio, blur_ratio=fix.chord_blur_ratio,
        )  # fmt: skip
        new: dict[str, Any] = {"crab_obs": obs, "crab_rad": crab, "crab_sigma_rad": crab_sig,
                               "geo_from_track": from_track, "heading_sigma_frac": 0.0,
                               "crab_applied_rad": ft.crab_applied_rad,
                               "geo_yaw_rad": geo, "from_track_since_s": since}  # fmt: skip
        if corr is None or not corr.factor > 0.0:
            return fix, None, 1.0, new
        psi = corr.yaw_rel_los_rad
        miss = span_factor(psi + ignored, fix.chord_ratio, fix.chord_blur_ratio) - corr.factor
        new["heading_sigma_frac"] = math.hypot(corr.sigma_factor, miss) / corr.factor
        new["crab_applied_rad"] = offset
        return compensate_fix(fix, corr), corr.yaw_rel_los_rad, corr.factor, new

    def _rescale(
        self, ft: FilterTrack, fix: CameraFix, yaw: float | None, new_crab: float
    ) -> float:
        """The factor by which the track's scale changes when the applied crab does.

        Monocular ranging knows the scale of the whole track only through the span model:
        when the crab estimate moves (it is first measured, or crosses the deadband), every
        earlier fix was scaled by the old g, so the state is re-scaled by g(new) / g(old) at
        the current yaw instead of taking the step as a sudden jump in range."""
        old = ft.crab_applied_rad
        if yaw is None or new_crab == old or not (math.isfinite(old) and math.isfinite(yaw)):
            return 1.0
        g_new = span_factor(yaw, fix.chord_ratio, fix.chord_blur_ratio)
        g_old = span_factor(yaw - new_crab + old, fix.chord_ratio, fix.chord_blur_ratio)
        if not (g_new > 0.0 and g_old > 0.0):
            return 1.0
        return g_new / g_old

    def _try_update(
        self, ft: FilterTrack, x: FloatArray, p: FloatArray, raw: CameraFix, t_s: float
    ) -> FilterTrack | None:
        """The updated track, or None when the fix falls outside the gate."""
        fix, yaw, factor, extra = self._compensated(ft, x, p, raw, t_s)
        scale = self._rescale(ft, raw, yaw, float(extra["crab_applied_rad"]))
        if scale != 1.0:
            # The whole track's scale moves by `scale`; how far it should have moved is
            # known no better than the move itself (the track's scale came from a mix of
            # fixes and the motion model), so the state carries that as a scale error:
            # P += (scale - 1)^2 x x' (position and velocity together, fully correlated).
            x, p = x * scale, p * scale * scale
            p = p + (scale - 1.0) ** 2 * np.outer(x, x)
        jac_fix = measurement_jacobian(fix.pos_cam_m)
        r = jac_fix @ fix.cov_cam_m2 @ jac_fix.T * self.meas_sigma_scale**2
        z = measurement(fix.pos_cam_m)
        h = np.zeros((3, 6))
        h[:, :3] = measurement_jacobian(x[:3])
        y = z - measurement(x[:3])
        s = h @ p @ h.T + r
        try:
            nis = float(y @ np.linalg.solve(s, y))
            k = np.linalg.solve(s, h @ p).T  # (6, 3) = P H' S^-1
        except np.linalg.LinAlgError:
            return None
        if not (math.isfinite(nis) and nis <= self.gate_chi2):
            return None
        i_kh = np.eye(6) - k @ h
        p_new = i_kh @ p @ i_kh.T + k @ r @ k.T
        x_new = x + k @ y
        if not (np.all(np.isfinite(x_new)) and np.all(np.isfinite(p_new)) and x_new[2] > 1.0):
            return None
        streak = ft.streak + 1
        hits = ft.hits + 1
        status = self._status_after_hit(ft, streak)
        if ft.status == TrackStatus.LOST:
            hits, streak, status = 1, 1, TrackStatus.TENTATIVE
        nis_avg = (1.0 - self.nis_alpha) * ft.nis_avg + self.nis_alpha * min(nis, 50.0)
        return FilterTrack(
            x_new, 0.5 * (p_new + p_new.T), t_s, status, hits, 0, t_s, 0,
            streak=streak, started_t_s=ft.started_t_s, last_fix_pos_m=raw.pos_cam_m.copy(),
            nis_avg=nis_avg, lost_since_s=None, yaw_rel_los_rad=yaw, heading_factor=factor,
            n_updates=ft.n_updates + 1, rescaled_by=scale, **extra,
        )  # fmt: skip

    def _status_after_hit(self, ft: FilterTrack, streak: int) -> TrackStatus:
        if ft.status == TrackStatus.CONFIRMED:
            return TrackStatus.CONFIRMED
        if ft.status == TrackStatus.COASTING:
            return TrackStatus.CONFIRMED if streak >= self.reconfirm_hits else ft.status
        return TrackStatus.CONFIRMED if streak >= self.confirm_hits else TrackStatus.TENTATIVE

    def _miss(
        self, ft: FilterTrack, x: FloatArray, p: FloatArray, t_s: float, *, rejected: bool
    ) -> FilterTrack | None:
        """No gated fix this frame: coast, go lost, or drop."""
        rejects = ft.rejected_in_row + (1 if rejected else 0)
        misses = ft.misses + 1
        status = ft.status
        lost_since = ft.lost_since_s
        hits = ft.hits
        if status == TrackStatus.TENTATIVE:
            if misses > self.tentative_misses:
                return None
        elif status == TrackStatus.LOST:
            if lost_since is None or t_s - lost_since > self.lost_keep_s:
                return None
        elif t_s - ft.last_fix_t_s > self.max_coast_s:
            status, lost_since, hits = TrackStatus.LOST, t_s, 0
        else:
            status = TrackStatus.COASTING
        return FilterTrack(
            x, p, t_s, status, hits, misses, ft.last_fix_t_s, rejects,
            streak=0, started_t_s=ft.started_t_s, last_fix_pos_m=ft.last_fix_pos_m,
            nis_avg=ft.nis_avg, lost_since_s=lost_since, yaw_rel_los_rad=ft.yaw_rel_los_rad,
            heading_factor=ft.heading_factor, n_updates=ft.n_updates,
            heading_sigma_frac=ft.heading_sigma_frac, crab_applied_rad=ft.crab_applied_rad,
            crab_obs=ft.crab_obs,
            crab_rad=ft.crab_rad, crab_sigma_rad=ft.crab_sigma_rad,
            geo_from_track=ft.geo_from_track, geo_yaw_rad=ft.geo_yaw_rad,
            from_track_since_s=ft.from_track_since_s,
        )  # fmt: skip


@dataclass(frozen=True, slots=True)
class SmoothedPoint:
    """One smoothed state: t_s, x (6,), p (6, 6)."""

    t_s: float
    x: FloatArray
    p: FloatArray


def rts_smooth(
    states: Sequence[FilterTrack], q_along_m2ps3: float, q_cross_m2ps3: float
) -> list[SmoothedPoint]:
    """Rauch-Tung-Striebel smoother over one track's filtered states (offline only).

    states: the filter's states of ONE track in time order (same started_t_s); returns the
    smoothed states at the same times. x_s[k] = x[k] + C (x_s[k+1] - F x[k]),
    C = P[k] F' (F P[k] F' + Q)^-1, P_s[k] = P[k] + C (P_s[k+1] - P_pred) C'.
    """
    n = len(states)
    if n == 0:
        return []
    xs = [s.x.copy() for s in states]
    ps = [s.p.copy() for s in states]
    for k in range(n - 2, -1, -1):
        dt = max(0.0, states[k + 1].t_s - states[k].t_s)
        f = transition(dt)
        q = process_noise(dt, states[k].x[:3], q_along_m2ps3, q_cross_m2ps3)
        p_pred = f @ states[k].p @ f.T + q
        try:
            c = np.linalg.solve(p_pred.T, (states[k].p @ f.T).T).T
        except np.linalg.LinAlgError:
            continue
        xs[k] = states[k].x + c @ (xs[k + 1] - f @ states[k].x)
        pk = states[k].p + c @ (ps[k + 1] - p_pred) @ c.T
        ps[k] = 0.5 * (pk + pk.T)
    return [SmoothedPoint(s.t_s, xs[i], ps[i]) for i, s in enumerate(states)]


def at_final_scale(states: Sequence[FilterTrack]) -> list[FilterTrack]:
    """One track's states (time order) re-expressed at the scale of its last one.

    When the applied crab moves, the filter re-scales its state (position and velocity) by
    rescaled_by (`ApproachFilter._rescale`: every earlier fix had been scaled by the old
    span factor), a step that its motion model does not hold. The smoother must not take it
    for motion: each earlier state is scaled by the product of the rescales after it, as
    the filter would have had them with the later crab (x by the product, P by its square).
    On seed 1's crab 20 (within 300 m, smoothed): mp4v 0.379 -> 0.140 m, H.264 0.362 ->
    0.193 m; its crab 10 0.845 -> 0.889 m and 0.780 -> 0.828 m (docs/core.md, session 11)."""
    out = list(states)
    scale = 1.0
    for k in range(len(out) - 2, -1, -1):
        scale *= out[k + 1].rescaled_by
        if scale != 1.0:
            out[k] = replace(out[k], x=out[k].x * scale, p=out[k].p * (scale * scale))
    return out


def smooth_outputs(
    items: Sequence[tuple[TrackOutput, TrackState | None]], filt: ApproachFilter
) -> list[TrackOutput]:
    """Offline (`track --smooth`): each output with its track's RTS-smoothed position and
    velocity. items: (output, the filter's state after that frame) in time order; outputs
    without a FilterTrack are returned unchanged. Segments are the runs of consecutive
    frames of one track (same started_t_s); validity, the protection level and the reported
    covariances stay what the causal monitor decided.

    The reported covariance is not the smoother's own: that left out the monitor's floors
    for the errors that do not average out over frames (service.tracking.integrity), and
    its 2-sigma held the truth in 0.36 (range) / 0.17 (3-D) of the valid frames of the mp4v
    approaches (seeds 1-4). The smoother's plus those floors under-covered in 3-D on H.264
    (0.82-0.91: a bearing bias does not smooth out) and in range on the departure (0.73,
    where the constant-velocity smoother is worse than the filter); the causal covariance
    covers 0.897 / 0.937 there (the lowest of the 18 runs of seeds 1-4 and the six
    scenarios, mp4v and H.264) and 0.97-1.00 elsewhere, more than needed where smoothing
    helps: conservative, as an uncertainty should err (docs/core.md, session 11).
    """
    out = [o for o, _ in items]
    i, n = 0, len(items)
    while i < n:
        st = items[i][1]
        if not isinstance(st, FilterTrack):
            i += 1
            continue
        j = i
        seg: list[FilterTrack] = []
        while j < n:
            sj = items[j][1]
            if not (isinstance(sj, FilterTrack) and sj.started_t_s == st.started_t_s):
                break
            seg.append(sj)
            j += 1
        seg = at_final_scale(seg)
        for k, sp in enumerate(rts_smooth(seg, filt.q_along_m2ps3, filt.q_cross_m2ps3)):
            o = out[i + k]
            if o.pos_cam_m is None:
                continue
            out[i + k] = replace(o, pos_cam_m=sp.x[:3].copy(), vel_cam_mps=sp.x[3:].copy())
        i = j
    return out
