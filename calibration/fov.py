"""Field of view <-> focal length for an undistorted pinhole (paper B §2.2).

f_px = W / (2 tan(HFOV / 2)), HFOV = 2 atan(W / (2 f_px)); the same with H and fy for the
vertical FOV, and the diagonal FOV is the angle between the rays through opposite image corners
when the principal point is at the centre: DFOV = 2 atan(sqrt((W / 2fx)^2 + (H / 2fy)^2)).
These are the same definitions as CameraIntrinsics.hfov_deg / vfov_deg.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from calibration.errors import CalibrationError


@dataclass(frozen=True, slots=True)
class FieldOfView:
    """Focal lengths in pixels and the three fields of view in degrees for one image size."""

    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    hfov_deg: float
    vfov_deg: float
    dfov_deg: float


def _check_size(width_px: int, height_px: int) -> None:
    if width_px <= 0 or height_px <= 0:
        raise CalibrationError(f"image size must be positive, got {width_px}x{height_px}")


def fov_from_focal(
    width_px: int, height_px: int, fx_px: float, fy_px: float | None = None
) -> FieldOfView:
    """FOVs (degrees) of a W x H image with focal lengths fx, fy (pixels; fy defaults to fx)."""
    _check_size(width_px, height_px)
    fy = fx_px if fy_px is None else fy_px
    if not (fx_px > 0 and fy > 0 and math.isfinite(fx_px) and math.isfinite(fy)):
        raise CalibrationError(f"focal length must be a positive number of pixels, got {fx_px}")
    tx, ty = width_px / (2.0 * fx_px), height_px / (2.0 * fy)
    return FieldOfView(
        width_px,
        height_px,
        fx_px,
        fy,
        math.degrees(2.0 * math.atan(tx)),
        math.degrees(2.0 * math.atan(ty)),
        math.degrees(2.0 * math.atan(math.hypot(tx, ty))),
    )


def focal_from_fov(
    width_px: int,
    height_px: int,
    hfov_deg: float | None = None,
    vfov_deg: float | None = None,
    dfov_deg: float | None = None,
) -> FieldOfView:
    """Square-pixel focal length from exactly one of the horizontal, vertical, diagonal FOV."""
    _check_size(width_px, height_px)
    given = [(n, v) for n, v in (("hfov", hfov_deg), ("vfov", vfov_deg), ("dfov", dfov_deg)) if v]
    if len(given) != 1:
        raise CalibrationError(f"give exactly one of --hfov, --vfov, --dfov, got {len(given)}")
    name, deg = given[0]
    if not 0.0 < deg < 180.0:
        raise CalibrationError(f"--{name} must be in (0, 180) degrees, got {deg}")
    half_tan = math.tan(math.radians(deg) / 2.0)
    extent = {
        "hfov": float(width_px),
        "vfov": float(height_px),
        "dfov": math.hypot(width_px, height_px),
    }[name]
    return fov_from_focal(width_px, height_px, extent / (2.0 * half_tan))


def focal_px_from_mm(focal_mm: float, pixel_pitch_um: float) -> float:
    """Focal length in pixels from the lens focal length (mm) and the sensor pixel pitch (um)."""
    if focal_mm <= 0 or pixel_pitch_um <= 0:
        raise CalibrationError(
            f"--focal-mm and --pixel-um must be > 0, got {focal_mm} and {pixel_pitch_um}"
        )
    return focal_mm * 1000.0 / pixel_pitch_um


def board_distance_for_fill_m(board_width_m: float, hfov_deg: float, fill: float) -> float:
    """Distance at which a board B wide spans `fill` of the image width: B / (2 tan(h/2) fill)."""
    return board_width_m / (2.0 * math.tan(math.radians(hfov_deg) / 2.0) * fill)
