"""LANDING_TARGET encoding and the image -> result path shared by the CLI and API."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from calibration.camera_file import CameraIntrinsics
from service.errors import InputError
from service.mark.attitude import Attitude
from service.mark.image_ranging import range_from_image
from service.mark.landing_target import (
    MAV_FRAME_BODY_FRD,
    landing_target_message,
    pack_landing_target,
)
from service.mark.render import MarkScene, render_mark

DEG = math.pi / 180.0
CAM = CameraIntrinsics.from_fov(640, 480, 40.0)
ATT = Attitude(3 * DEG, 2 * DEG, -4 * DEG, 23 * DEG)
SCENE = MarkScene(80.0 / math.tan(20 * DEG), -2 * DEG, 80.0)


def _decode(raw: bytes) -> mavlink2.MAVLink_landing_target_message:
    parser = mavlink2.MAVLink(None)
    msgs = parser.parse_buffer(raw)
    assert msgs is not None and len(msgs) == 1
    msg = msgs[0]
    assert isinstance(msg, mavlink2.MAVLink_landing_target_message)
    return msg


def test_exact_result_round_trips_through_the_wire() -> None:
    img = render_mark(CAM, SCENE, ATT, noise_sigma=1.0, seed=2)
    res = range_from_image(img, CAM, ATT, 80.0, exact=True)
    assert res.exact is not None
    msg = _decode(pack_landing_target(landing_target_message(res, CAM, ATT, 1_234_567)))
    assert msg.time_usec == 1_234_567
    assert msg.frame == MAV_FRAME_BODY_FRD
    assert msg.position_valid == 1
    assert msg.distance == pytest.approx(SCENE.sr_m, rel=1e-3)
    # body FRD position has the slant range as its length, and lies ahead and below
    pos = np.array([msg.x, msg.y, msg.z])
    assert np.linalg.norm(pos) == pytest.approx(SCENE.sr_m, rel=1e-3)
    assert msg.x > 0 and msg.z > 0
    # the mark is 2 deg left of the runway axis, the nose 4 deg left: it is right of the axis
    assert msg.angle_x > 0
    assert msg.size_x == pytest.approx(res.measurement.x_px / CAM.fx, rel=1e-5)


def test_paper_only_result_has_no_position() -> None:
    img = render_mark(CAM, SCENE, ATT)
    res = range_from_image(img, CAM, ATT, 80.0)
    assert res.exact is None
    msg = _decode(pack_landing_target(landing_target_message(res, CAM, ATT, 0)))
    assert msg.position_valid == 0
    assert (msg.x, msg.y, msg.z) == (0.0, 0.0, 0.0)
    assert msg.distance == pytest.approx(res.paper.sr_m, rel=1e-5)


def test_range_from_image_edge_dict() -> None:
    img = render_mark(CAM, SCENE, ATT)
    data = range_from_image(
        img, CAM, ATT, 80.0, exact=True, approach_angle_rad=5 * DEG
    ).as_edge_dict()
    assert {"theta_deg", "gr_m", "sr_m", "gr_prime_m", "d1_m", "d2_m"} <= set(data)
    assert data["d1_m"] == pytest.approx(data["gr_prime_m"] * math.sin(5 * DEG))
    assert data["exact"]["gr_m"] == pytest.approx(SCENE.gr_m, rel=1e-3)
    assert data["measurement"]["quality"] > 0.8


def test_range_from_image_bad_input() -> None:
    img = render_mark(CAM, SCENE, ATT)
    with pytest.raises(InputError, match="no mark found"):
        range_from_image(np.full((480, 640), 30, np.uint8), CAM, ATT, 80.0)
    with pytest.raises(InputError, match="camera file is for 640x480 images but the image is"):
        range_from_image(img[:240], CAM, ATT, 80.0)
    with pytest.raises(InputError, match="altitude must be > 0"):
        range_from_image(img, CAM, ATT, 0.0)
    with pytest.raises(InputError, match="yaw must be strictly between -90 and 90"):
        range_from_image(img, CAM, Attitude(yaw_rad=120 * DEG), 80.0)
