"""Aircraft attitude and the camera mount: the rotation from the camera frame to the level frame.

Frames (right-handed, metres):
- level: origin at the camera centre; x forward along the yaw reference (the runway axis,
  landing direction), y right, z down. The ground (and the mark) is the plane z = h.
- body: x nose, y right wing, z down. level_from_body = Rz(yaw) Ry(pitch) Rx(roll)
  (aerospace z-y-x order; pitch > 0 nose up, roll > 0 right wing down, yaw > 0 nose right of
  the runway axis).
- camera: x right, y down, z optical axis (OpenCV), mounted looking along the nose and
  tilted down by camera_tilt_rad (0 = the paper's forward-looking camera).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from service.errors import InputError

FloatArray = npt.NDArray[np.float64]

HALF_PI = math.pi / 2.0


@dataclass(frozen=True, slots=True)
class Attitude:
    """Aircraft attitude (radians) and the camera's downward mount tilt (radians)."""

    pitch_rad: float = 0.0
    roll_rad: float = 0.0
    yaw_rad: float = 0.0
    camera_tilt_rad: float = 0.0

    def validate(self) -> None:
        """Raise InputError naming the first angle out of range (expected vs got)."""
        for name, value, limit in (
            ("pitch", self.pitch_rad, HALF_PI),
            ("roll", self.roll_rad, HALF_PI),
            ("yaw", self.yaw_rad, math.pi),
            ("camera tilt", self.camera_tilt_rad, HALF_PI),
        ):
            if not math.isfinite(value):
                raise InputError(f"{name} must be a finite angle, got {value}")
            strict = name in ("pitch", "roll")
            ok = -limit < value < limit if strict else -limit <= value <= limit
            if not ok:
                bound = "strictly " if strict else ""
                raise InputError(
                    f"{name} must be {bound}between {-math.degrees(limit):g} and "
                    f"{math.degrees(limit):g} degrees, got {math.degrees(value):g}"
                )


def _rx(a: float) -> FloatArray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _ry(a: float) -> FloatArray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rz(a: float) -> FloatArray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def body_from_camera(camera_tilt_rad: float) -> FloatArray:
    """(3, 3) rotation; columns are the camera x, y, z axes in the body frame."""
    c, s = math.cos(camera_tilt_rad), math.sin(camera_tilt_rad)
    x_cam = [0.0, 1.0, 0.0]  # right wing
    y_cam = [-s, 0.0, c]  # down, tipped back by the tilt
    z_cam = [c, 0.0, s]  # along the nose, tipped down by the tilt
    return np.array([x_cam, y_cam, z_cam], dtype=np.float64).T


def level_from_camera(att: Attitude) -> FloatArray:
    """(3, 3) rotation taking camera-frame vectors to the level frame."""
    level_from_body = _rz(att.yaw_rad) @ _ry(att.pitch_rad) @ _rx(att.roll_rad)
    return np.asarray(level_from_body @ body_from_camera(att.camera_tilt_rad), dtype=np.float64)
