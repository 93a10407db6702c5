"""The simulated site: the rigid runway -> camera transform equals the station's pymap3d chain."""

from __future__ import annotations

import numpy as np
import pytest

from calibration.station import camera_angles_deg, runway_to_camera
from service.sim.scenario import make_scenario
from service.sim.site import build_camera, build_station, camera_from_runway


@pytest.mark.parametrize("name", ["approach", "departure"])
def test_rigid_transform_matches_geodesy(name: str) -> None:
    st = build_station(make_scenario(name, seed=1))
    t = camera_from_runway(st)
    rng = np.random.default_rng(0)
    pts = rng.uniform([-5000, -500, 0], [2000, 500, 400], (50, 3))
    assert t.apply(pts) == pytest.approx(runway_to_camera(st, pts), abs=1e-3)
    assert t.rot.T @ t.rot == pytest.approx(np.eye(3), abs=1e-12)


def test_camera_is_beside_the_runway_looking_down_the_approach() -> None:
    sc = make_scenario("approach", seed=1)
    st = build_station(sc)
    az, el, roll = camera_angles_deg(st.camera_pose.r_enu_cam)
    back = (sc.runway_heading_deg + 180.0) % 360.0
    assert abs((az - back + 180) % 360 - 180) < 10.0  # looks back down the approach
    assert 0.0 < el < 3.0 and roll == pytest.approx(0.0, abs=1e-9)
    cam = build_camera(sc)
    assert cam.hfov_deg == pytest.approx(20.0) and cam.image_size_wh == (1280, 720)
