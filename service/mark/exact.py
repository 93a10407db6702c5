"""Beyond paper A: the exact position of the mark from the full camera model.

Given the camera intrinsics (with distortion), the attitude (`service.mark.attitude`) and the
altitude h, every image point of the mark's rim defines a ray that meets the ground plane
z = h (level frame) at a point of the rim itself. So:

1. undistort the measured contour to ideal pinhole coordinates and fit an ellipse there (the
   perspective image of a circle is exactly a conic once distortion is removed);
2. sample that ellipse, rotate its rays into the level frame, intersect them with z = h;
3. fit a circle to the ground points: its centre is the mark centre (not the back-projection
   of the image ellipse's centre, which is biased under perspective), its radius the mark's.

GR = |centre_xy|, SR = |centre|, theta = atan(h / GR) (true depression of the centre),
psi = atan2(right, forward) from the yaw reference (the runway axis), bearing from the nose =
psi - yaw, and GR', d1, d2 from the paper's eqs. (16)-(18) with this psi.

Ground points scale linearly with h, so with a known diameter D the altitude follows from the
image alone: h_D = D / (2 r_1), r_1 = the circle radius at h = 1 m: a cross-check of the
radio altimeter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from calibration.camera_file import CameraIntrinsics
from service.errors import InputError
from service.geometry.pinhole import undistort_to_normalized
from service.mark.attitude import Attitude, level_from_camera
from service.mark.equations import eq16_gr_prime_m, eq17_d1_m, eq18_d2_m
from service.mark.measure import fit_ellipse

FloatArray = npt.NDArray[np.float64]

ELLIPSE_SAMPLES = 720
MIN_RAY_DOWN = 1e-9  # a ray must point below the horizon to meet the ground
GAUSS_NEWTON_STEPS = 10


@dataclass(frozen=True, slots=True)
class ExactSolution:
    """The mark centre relative to the camera, from the full camera model.

    centre_level_m: (3,) forward (runway axis), right, down (= altitude), m.
    theta_rad: depression of the line of sight to the centre. gr_m, sr_m: ground and slant
    range to the centre. approach_angle_rad: psi, direction of the centre from the runway
    axis (+ right). bearing_rad: from the aircraft's nose (+ right). gr_prime_m, d1_m, d2_m:
    paper A eqs. (16)-(18) with this GR and psi. diameter_at_altitude_m: the mark diameter
    implied by the altimeter. altitude_from_diameter_m: h from the known D (None without D).
    circle_rms_m: RMS distance of the back-projected rim from the fitted circle.
    """

    centre_level_m: FloatArray
    theta_rad: float
    gr_m: float
    sr_m: float
    approach_angle_rad: float
    bearing_rad: float
    gr_prime_m: float
    d1_m: float
    d2_m: float
    diameter_at_altitude_m: float
    altitude_from_diameter_m: float | None
    circle_rms_m: float

    def as_edge_dict(self) -> dict[str, float | None]:
        """Degrees and metres, for the CLI and API."""
        return {
            "theta_deg": math.degrees(self.theta_rad),
            "gr_m": self.gr_m,
            "sr_m": self.sr_m,
            "gr_prime_m": self.gr_prime_m,
            "d1_m": self.d1_m,
            "d2_m": self.d2_m,
            "approach_angle_deg": math.degrees(self.approach_angle_rad),
            "bearing_deg": math.degrees(self.bearing_rad),
            "forward_m": float(self.centre_level_m[0]),
            "right_m": float(self.centre_level_m[1]),
            "diameter_at_altitude_m": self.diameter_at_altitude_m,
            "altitude_from_diameter_m": self.altitude_from_diameter_m,
            "circle_rms_m": self.circle_rms_m,
        }


def fit_circle(pts_xy: FloatArray) -> tuple[FloatArray, float, float]:
    """(N, 2) points -> centre (2,), radius, RMS residual. Algebraic (Kasa) start, then
    Gauss-Newton on the geometric distances."""
    x, y = pts_xy[:, 0], pts_xy[:, 1]
    a = np.column_stack([2.0 * x, 2.0 * y, np.ones_like(x)])
    sol, *_ = np.linalg.lstsq(a, x * x + y * y, rcond=None)
    c = sol[:2].astype(np.float64)
    r = math.sqrt(max(float(sol[2] + c @ c), 0.0))
    for _ in range(GAUSS_NEWTON_STEPS):
        d = pts_xy - c
        dist = np.hypot(d[:, 0], d[:, 1])
        dist = np.maximum(dist, 1e-12)
        res = dist - r
        jac = np.column_stack([-d[:, 0] / dist, -d[:, 1] / dist, -np.ones_like(dist)])
        step, *_ = np.linalg.lstsq(jac, -res, rcond=None)
        c = c + step[:2]
        r = r + float(step[2])
        if float(np.abs(step).max()) < 1e-12 * max(r, 1.0):
            break
    d = pts_xy - c
    rms = float(np.sqrt(np.mean((np.hypot(d[:, 0], d[:, 1]) - r) ** 2)))
    return c, r, rms


def ground_points_at_unit_altitude(
    cam: CameraIntrinsics, contour_uv: FloatArray, att: Attitude
) -> FloatArray:
    """(N, 2) distorted contour pixels -> (720, 2) rim points on the plane 1 m below the
    camera, level frame (forward, right). InputError if a ray does not reach the ground."""
    xy = undistort_to_normalized(cam, np.asarray(contour_uv, dtype=np.float64))
    f = 0.5 * (cam.fx + cam.fy)  # fit in ideal-pixel units for conditioning
    ell = fit_ellipse(xy * f)
    if ell is None:
        raise InputError("the mark's contour does not fit an ellipse after undistortion")
    ideal = ell.sample(ELLIPSE_SAMPLES) / f
    rays_cam = np.column_stack([ideal, np.ones(len(ideal))])
    rays_level = rays_cam @ level_from_camera(att).T
    if np.any(rays_level[:, 2] <= MIN_RAY_DOWN):
        raise InputError(
            "part of the mark is at or above the horizon for the given pitch, roll and camera "
            "tilt: the attitude does not match the image"
        )
    return np.asarray(rays_level[:, :2] / rays_level[:, 2:3], dtype=np.float64)


def solve_exact(
    cam: CameraIntrinsics,
    contour_uv: FloatArray,
    att: Attitude,
    altitude_m: float,
    diameter_m: float | None = None,
) -> ExactSolution:
    """The mark centre from the contour (N, 2) px, attitude and altitude (m); see module doc.

    With diameter_m, also the altitude implied by the mark's known size.
    """
    if not (math.isfinite(altitude_m) and altitude_m > 0.0):
        raise InputError(f"altitude must be > 0 m above the mark, got {altitude_m:g}")
    if diameter_m is not None and not (math.isfinite(diameter_m) and diameter_m > 0.0):
        raise InputError(f"mark diameter must be > 0 m, got {diameter_m:g}")
    att.validate()
    unit = ground_points_at_unit_altitude(cam, contour_uv, att)
    c1, r1, rms1 = fit_circle(unit)
    centre = np.array([c1[0] * altitude_m, c1[1] * altitude_m, altitude_m])
    gr = math.hypot(centre[0], centre[1])
    psi = math.atan2(centre[1], centre[0])
    bearing = (psi - att.yaw_rad + math.pi) % (2.0 * math.pi) - math.pi
    d_for_paper = diameter_m if diameter_m is not None else 2.0 * r1 * altitude_m
    return ExactSolution(
        centre_level_m=centre,
        theta_rad=math.atan2(altitude_m, gr),
        gr_m=gr,
        sr_m=math.hypot(gr, altitude_m),
        approach_angle_rad=psi,
        bearing_rad=bearing,
        gr_prime_m=eq16_gr_prime_m(gr, d_for_paper),
        d1_m=eq17_d1_m(gr, d_for_paper, psi),
        d2_m=eq18_d2_m(gr, d_for_paper, psi),
        diameter_at_altitude_m=2.0 * r1 * altitude_m,
        altitude_from_diameter_m=None if diameter_m is None else diameter_m / (2.0 * r1),
        circle_rms_m=rms1 * altitude_m,
    )
