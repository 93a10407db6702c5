"""From one image to paper A's answer (and optionally the exact one): shared by the CLI and
the API. Pure: the caller decodes the image and loads the camera file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from calibration.camera_file import CameraIntrinsics
from service.errors import InputError
from service.mark.attitude import Attitude
from service.mark.equations import DEFAULT_DIAMETER_M, PaperSolution, solve_paper
from service.mark.exact import ExactSolution, solve_exact
from service.mark.measure import MarkMeasurement, MeasureParams, measure_mark


@dataclass(frozen=True, slots=True)
class ImageRangingResult:
    """The measured ellipse, the paper's solution on it, and the exact one if asked for."""

    measurement: MarkMeasurement
    paper: PaperSolution
    exact: ExactSolution | None

    def as_edge_dict(self) -> dict[str, Any]:
        """The paper's keys at the top (theta_deg, gr_m, sr_m, gr_prime_m, d1_m, d2_m), then
        "measurement" and "exact" (null unless asked for)."""
        m = self.measurement
        out: dict[str, Any] = dict(self.paper.as_edge_dict())
        out["measurement"] = {
            "x_px": m.x_px,
            "y_px": m.y_px,
            "major_px": m.major_px,
            "minor_px": m.minor_px,
            "angle_deg": math.degrees(m.angle_rad),
            "centre_u_px": float(m.centre_uv[0]),
            "centre_v_px": float(m.centre_uv[1]),
            "quality": m.quality,
            "fit_rms_px": m.fit_rms_px,
            "contrast": m.contrast,
        }
        out["exact"] = None if self.exact is None else self.exact.as_edge_dict()
        return out


def check_image_matches_camera(image: npt.NDArray[np.generic], cam: CameraIntrinsics) -> None:
    """InputError if the image is not the size the camera file was calibrated for."""
    h, w = np.asarray(image).shape[:2]
    cw, ch = cam.image_size_wh
    if (w, h) != (cw, ch):
        raise InputError(
            f"the camera file is for {cw}x{ch} images but the image is {w}x{h}: "
            "use the camera file calibrated for this camera and resolution"
        )


def range_from_image(
    image: npt.NDArray[np.generic],
    cam: CameraIntrinsics,
    att: Attitude,
    altitude_m: float,
    *,
    approach_angle_rad: float = 0.0,
    diameter_m: float = DEFAULT_DIAMETER_M,
    exact: bool = False,
    params: MeasureParams | None = None,
) -> ImageRangingResult:
    """Measure the mark, apply paper A's eqs. (13)-(18) to its extents (x' = across,
    y'' = along, px) with the aircraft's pitch, roll, yaw, and, if exact, solve the full
    camera model (`service.mark.exact`). InputError when there is no mark or bad input."""
    check_image_matches_camera(image, cam)
    att.validate()
    # validate the scalar inputs before the (slower) image search
    solve_paper(
        1.0,
        1.0,
        altitude_m,
        pitch_rad=att.pitch_rad,
        roll_rad=att.roll_rad,
        yaw_rad=att.yaw_rad,
        approach_angle_rad=approach_angle_rad,
        diameter_m=diameter_m,
    )
    p = params or MeasureParams()
    m = measure_mark(image, p)
    if m is None:
        raise InputError(
            "no mark found in the image: expected one bright elliptical blob of >= "
            f"{p.min_area_px} px, not touching the border, brighter than the ground by >= "
            f"{p.min_contrast:g} grey levels, ellipse-fit quality >= {p.min_quality:g}"
        )
    paper = solve_paper(
        m.x_px,
        m.y_px,
        altitude_m,
        pitch_rad=att.pitch_rad,
        roll_rad=att.roll_rad,
        yaw_rad=att.yaw_rad,
        approach_angle_rad=approach_angle_rad,
        diameter_m=diameter_m,
    )
    ex = solve_exact(cam, m.contour_uv, att, altitude_m, diameter_m) if exact else None
    return ImageRangingResult(m, paper, ex)
