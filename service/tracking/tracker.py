"""The track stage: a replaceable object that turns per-frame fixes into a track.

`TrackStage` is the interface the pipeline calls; `CvTracker` is the first implementation (a
constant-velocity Kalman filter with simple acquire / confirm / coast / lost logic). A deeper
tracker (issue 4: track management, heading compensation, integrity) replaces it by
implementing the same two methods.

Honesty rules: a track is valid only once `confirm_hits` consecutive gated fixes agree, and
it turns invalid on the first frame without a gated fix (coasting); after `max_coast_s`
without one it is dropped and the chain searches the whole frame again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from service.tracking import kalman
from service.tracking.kalman import FloatArray
from service.tracking.output import CameraFix, TrackStatus

# chi-square, 3 degrees of freedom, 99.9 %.
CHI2_3DOF_999 = 16.27
# 2.5 sigma for a 3-D position bound (protection level from the covariance's largest axis).
PROTECTION_K = 5.33


@dataclass(frozen=True, slots=True)
class TrackState:
    """x: (6,) [pos m, vel m/s] camera frame; p: (6, 6); t_s: time of x; hits/misses counters."""

    x: FloatArray
    p: FloatArray
    t_s: float
    status: TrackStatus
    hits: int
    misses: int
    last_fix_t_s: float
    rejected_in_row: int = 0


@dataclass(frozen=True, slots=True)
class Prediction:
    """The track predicted to t_s: pos_cam_m (3,), cov_cam_m2 (3, 3)."""

    pos_cam_m: FloatArray
    cov_cam_m2: FloatArray


class TrackStage(Protocol):
    """What the pipeline needs from a tracker."""

    def predict(self, track: TrackState, t_s: float) -> Prediction: ...

    def advance(
        self, track: TrackState | None, fix: CameraFix | None, t_s: float
    ) -> TrackState | None: ...


@dataclass(frozen=True, slots=True)
class CvTracker:
    """Constant-velocity Kalman tracker.

    accel_psd_m2ps3: white-acceleration spectral density; init_vel_sigma_mps: velocity
    uncertainty of a new track; confirm_hits: consecutive gated fixes before valid;
    max_coast_s: time without a gated fix before the track is dropped; gate_chi2: gate on the
    squared Mahalanobis distance of the innovation; max_rejects: consecutive out-of-gate
    fixes after which the track restarts on the new fixes (it was following the wrong thing).
    """

    accel_psd_m2ps3: float = 4.0
    init_vel_sigma_mps: float = 80.0
    confirm_hits: int = 5
    max_coast_s: float = 1.0
    gate_chi2: float = CHI2_3DOF_999
    max_rejects: int = 5

    def predict(self, track: TrackState, t_s: float) -> Prediction:
        dt = max(0.0, t_s - track.t_s)
        x, p = kalman.predict(track.x, track.p, dt, self.accel_psd_m2ps3)
        return Prediction(x[:3].copy(), p[:3, :3].copy())

    def start(self, fix: CameraFix, t_s: float) -> TrackState:
        x = np.concatenate([fix.pos_cam_m, np.zeros(3)])
        p = np.zeros((6, 6))
        p[:3, :3] = fix.cov_cam_m2
        p[3:, 3:] = np.eye(3) * self.init_vel_sigma_mps**2
        status = TrackStatus.CONFIRMED if self.confirm_hits <= 1 else TrackStatus.TENTATIVE
        return TrackState(x, p, t_s, status, 1, 0, t_s)

    def advance(
        self, track: TrackState | None, fix: CameraFix | None, t_s: float
    ) -> TrackState | None:
        """New track state at t_s given this frame's fix (None = nothing measured)."""
        if track is None:
            return None if fix is None else self.start(fix, t_s)
        dt = max(0.0, t_s - track.t_s)
        x, p = kalman.predict(track.x, track.p, dt, self.accel_psd_m2ps3)
        if fix is not None:
            y, s = kalman.innovation(x, p, fix.pos_cam_m, fix.cov_cam_m2)
            if kalman.mahalanobis2(y, s) <= self.gate_chi2:
                x, p = kalman.update(x, p, fix.pos_cam_m, fix.cov_cam_m2)
                hits = track.hits + 1
                confirmed = track.status == TrackStatus.CONFIRMED or (
                    track.status == TrackStatus.COASTING and track.hits >= self.confirm_hits
                )
                status = (
                    TrackStatus.CONFIRMED
                    if confirmed or hits >= self.confirm_hits
                    else TrackStatus.TENTATIVE
                )
                return TrackState(x, p, t_s, status, hits, 0, t_s, 0)
            if track.status == TrackStatus.TENTATIVE or track.rejected_in_row + 1 >= (
                self.max_rejects
            ):
                return self.start(fix, t_s)
        if t_s - track.last_fix_t_s > self.max_coast_s:
            return None
        status = TrackStatus.COASTING if track.hits >= 1 else TrackStatus.TENTATIVE
        if track.status == TrackStatus.TENTATIVE:
            status = TrackStatus.TENTATIVE
        rejects = track.rejected_in_row + (1 if fix is not None else 0)
        return TrackState(
            x, p, t_s, status, track.hits, track.misses + 1, track.last_fix_t_s, rejects
        )


def protection_level_m(cov_cam_m2: FloatArray) -> float:
    """A position error bound: PROTECTION_K times the largest 1-sigma axis of the covariance."""
    return PROTECTION_K * math.sqrt(max(float(np.linalg.eigvalsh(cov_cam_m2).max()), 0.0))
