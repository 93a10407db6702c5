"""What the core chain hands to every consumer (CSV writer, API, recorder, uplink).

Fields may be added; none may be renamed (the API, recorder and uplink read them).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


class TrackStatus(StrEnum):
    SEARCHING = "searching"
    TENTATIVE = "tentative"
    CONFIRMED = "confirmed"
    COASTING = "coasting"
    LOST = "lost"


@dataclass(frozen=True, slots=True)
class WingspanMeasurement:
    """The two wing tips found in one frame.

    tips_uv: (2, 2) float64 distorted pixel coordinates, row 0 the left-most tip.
    span_px: distance between the tips in pixels. quality: 0..1 (1 = clean, sharp, unoccluded).
    sigma_span_px: 1-sigma uncertainty of span_px. fuselage_offset_frac: where the fuselage
    stands between the tips, from their midpoint as a fraction of the span (None when not
    taken; service.vision.target.fuselage_peak). bearing_only: not a wingspan measurement but
    the direction of a far track's fuselage (service.tracking.bearing_hold): tips placed on
    the predicted span about it, no span measured.
    """

    tips_uv: FloatArray
    span_px: float
    sigma_span_px: float
    quality: float
    fuselage_offset_frac: float | None = None
    bearing_only: bool = False


@dataclass(frozen=True, slots=True)
class CameraFix:
    """One frame's position measurement in the camera frame (x right, y down, z forward).

    pos_cam_m: (3,) wing-tip midpoint, metres. cov_cam_m2: (3, 3) covariance, m^2.
    range_m: measured range to the midpoint; sigma_range_m its 1-sigma.
    """

    t_s: float
    pos_cam_m: FloatArray
    cov_cam_m2: FloatArray
    range_m: float
    sigma_range_m: float
    # The wing's yaw to the plane perpendicular to the line of sight measured in the image
    # (fin offset between the tips, service.tracking.heading.yaw_from_fin) and its 1-sigma,
    # radians; None when the image did not show it.
    yaw_img_rad: float | None = None
    sigma_yaw_img_rad: float | None = None
    # The span model of the measured tips: span = (f / R) (b cos psi + k b |sin psi|), k the
    # tip chord seen beyond the tips over the wingspan, and its 1-sigma
    # (service.tracking.heading; 0 = the tips are the mid-chord points, paper B's cos psi).
    chord_ratio: float = 0.0
    sigma_chord_ratio: float = 0.0
    # The blur of a thin tip corner over the span (pixels / span_px; 0 = none).
    chord_blur_ratio: float = 0.0
    # A bearing-only fix (service.tracking.bearing_hold): direction measured, range the
    # track's own prediction (sigma_range_m says so); never evidence of the range.
    bearing_only: bool = False


# TrackOutput.refused: the fuselage stood off the tips' midpoint by more than the chain allows
# (service.pipeline._fuselage_offset_limit): a tip on something beside the wing, or a crab,
# which without the aircraft model (fin_arm_m) the chain does not measure.
REFUSED_OFF_CENTRE = "fuselage-off-centre"


@dataclass(frozen=True, slots=True)
class TrackOutput:
    """The chain's output for one frame.

    valid: True only when pos_cam_m is a position the station stands behind (confirmed
    track, integrity within limits). When False, consumers must not use the position for
    guidance; it may still be shown, marked invalid.
    pos_cam_m, vel_cam_mps: (3,) filtered state in the camera frame; cov_cam_m2: (3, 3)
    position covariance; None when there is no track.
    protection_level_m: integrity bound on the position error (None without a track).
    measurement / fix: the raw measurement of this frame (None if nothing measured).
    gate_xyxy: the search window used this frame (None = whole frame).
    """

    seq: int
    t_s: float
    valid: bool
    status: TrackStatus
    pos_cam_m: FloatArray | None = None
    vel_cam_mps: FloatArray | None = None
    cov_cam_m2: FloatArray | None = None
    protection_level_m: float | None = None
    measurement: WingspanMeasurement | None = None
    fix: CameraFix | None = None
    gate_xyxy: tuple[int, int, int, int] | None = None
    # (3, 3) velocity covariance in the camera frame, (m/s)^2; None when the tracker has none
    # (the uplink then reports no speed accuracy rather than inventing one).
    cov_vel_cam_m2ps2: FloatArray | None = None
    # Why this frame's span measurement was refused, when the chain names it (None
    # otherwise): REFUSED_OFF_CENTRE.
    refused: str | None = None

    @property
    def range_m(self) -> float | None:
        return None if self.pos_cam_m is None else float(np.linalg.norm(self.pos_cam_m))
