"""MAVLink LANDING_TARGET (#149) from an image ranging result: pure encoding, no transport.

The companion computer's uplink sends the message; this module only builds it with
pymavlink's `landing_target_encode`. Conventions (MAVLink LANDING_TARGET):
- angle_x, angle_y: the mark centre's angular offset from the optical axis (rad), camera
  x right and y down; the exact centre when solved, else the measured ellipse centre.
- distance: slant range (m), exact if solved, else paper A's SR (eq. (15)).
- size_x, size_y: the ellipse's angular extents across and along (rad).
- x, y, z: the mark centre in MAV_FRAME_BODY_FRD (m), only with the exact solution
  (position_valid = 1); zeros and position_valid = 0 otherwise.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink2

from calibration.camera_file import CameraIntrinsics
from service.geometry.pinhole import undistort_to_normalized
from service.mark.attitude import Attitude, body_from_camera, level_from_camera
from service.mark.image_ranging import ImageRangingResult

MAV_FRAME_BODY_FRD = 12
LANDING_TARGET_TYPE_VISION_OTHER = 3
IDENTITY_QUATERNION_WXYZ = (1.0, 0.0, 0.0, 0.0)
POSITION_VALID = 1
POSITION_NOT_VALID = 0


def landing_target_message(
    result: ImageRangingResult,
    cam: CameraIntrinsics,
    att: Attitude,
    time_usec: int,
    target_num: int = 0,
) -> mavlink2.MAVLink_landing_target_message:
    """Build LANDING_TARGET for one result; time_usec is the image's capture time (us)."""
    m = result.measurement
    if result.exact is not None:
        rot = level_from_camera(att)  # camera -> level
        centre_cam = rot.T @ result.exact.centre_level_m
        angle_x = math.atan2(float(centre_cam[0]), float(centre_cam[2]))
        angle_y = math.atan2(float(centre_cam[1]), float(centre_cam[2]))
        pos_body = body_from_camera(att.camera_tilt_rad) @ centre_cam  # body FRD
        distance = result.exact.sr_m
        xyz = (float(pos_body[0]), float(pos_body[1]), float(pos_body[2]))
        valid = POSITION_VALID
    else:
        xy = undistort_to_normalized(cam, m.centre_uv.reshape(1, 2)).reshape(2)
        angle_x, angle_y = math.atan(float(xy[0])), math.atan(float(xy[1]))
        distance = result.paper.sr_m
        xyz = (0.0, 0.0, 0.0)
        valid = POSITION_NOT_VALID
    mav = mavlink2.MAVLink(None)
    return mav.landing_target_encode(
        time_usec=int(time_usec),
        target_num=int(target_num),
        frame=MAV_FRAME_BODY_FRD,
        angle_x=angle_x,
        angle_y=angle_y,
        distance=float(distance),
        size_x=m.x_px / cam.fx,
        size_y=m.y_px / cam.fy,
        x=xyz[0],
        y=xyz[1],
        z=xyz[2],
        q=IDENTITY_QUATERNION_WXYZ,
        type=LANDING_TARGET_TYPE_VISION_OTHER,
        position_valid=valid,
    )


def pack_landing_target(
    msg: mavlink2.MAVLink_landing_target_message, system_id: int = 1, component_id: int = 191
) -> bytes:
    """The MAVLink 2 wire bytes of one message (sequence 0; the uplink numbers its own)."""
    mav = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
    return bytes(msg.pack(mav))
