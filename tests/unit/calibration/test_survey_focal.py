"""Long-lens fallback: the focal length solved from surveyed landmarks (one image)."""

from __future__ import annotations

import numpy as np
import pytest

from calibration.camera_file import CameraIntrinsics
from calibration.errors import CalibrationError
from calibration.pose import SurveyPoint, solve_camera_pose
from calibration.station import geodetic_to_enu
from calibration.survey_focal import MIN_FOCAL_POINTS, refine_focal_from_survey
from tests.unit.calibration.scene import make_scene, rotation_error_deg


def _scaled(cam: CameraIntrinsics, factor: float) -> CameraIntrinsics:
    k = cam.camera_matrix.copy()
    k[0, 0] *= factor
    k[1, 1] *= factor
    return CameraIntrinsics(k, cam.dist_coeffs, cam.image_size_wh)


def _points(seed: int) -> list[SurveyPoint]:
    s = make_scene(seed)
    return [
        SurveyPoint(n, (float(g[0]), float(g[1]), float(g[2])), (float(u[0]), float(u[1])), "")
        for n, g, u in zip(s.names, s.lla, s.picked_uv, strict=True)
    ]


@pytest.mark.parametrize("factor", [0.97, 1.03])
def test_recovers_focal_length_from_a_wrong_file(factor: float) -> None:
    s = make_scene(11)
    pts = _points(11)
    refit = refine_focal_from_survey(_scaled(s.camera, factor), pts)
    assert refit.camera.fx == pytest.approx(s.camera.fx, rel=0.001)
    assert refit.camera.fy == pytest.approx(s.camera.fy, rel=0.001)
    assert refit.ratio == pytest.approx(1.0 / factor, rel=0.001)
    assert 0.0 < refit.ratio_std < 0.001
    assert refit.camera.cx == s.camera.cx and refit.n_points == len(pts)
    # The pose solved with the refitted camera meets the pose bar again.
    res = solve_camera_pose(refit.camera, pts)
    p = res.pose.position
    d = geodetic_to_enu(s.position, np.array([p.lat_deg, p.lon_deg, p.height_m]))
    assert np.linalg.norm(d) < 0.1
    assert rotation_error_deg(res.pose.r_enu_cam, s.r_enu_cam) < 0.05


def test_wrong_focal_length_spoils_the_pose_without_refit() -> None:
    s = make_scene(11)
    res = solve_camera_pose(_scaled(s.camera, 1.03), _points(11))
    p = res.pose.position
    d = geodetic_to_enu(s.position, np.array([p.lat_deg, p.lon_deg, p.height_m]))
    assert np.linalg.norm(d) > 0.5 or res.rms_px > 2.0


def test_needs_six_points() -> None:
    s = make_scene(11)
    with pytest.raises(CalibrationError, match=f"needs >= {MIN_FOCAL_POINTS} consistent"):
        refine_focal_from_survey(s.camera, _points(11)[:5])
