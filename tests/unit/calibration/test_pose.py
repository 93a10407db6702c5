"""Surveyed pose: PnP + RANSAC recovers a known camera; survey CSV and runway frame."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pymap3d
import pytest

from calibration.errors import CalibrationError
from calibration.pose import (
    RunwayOptions,
    SurveyPoint,
    load_survey,
    runway_from_survey,
    solve_camera_pose,
)
from calibration.station import geodetic_to_enu
from tests.unit.calibration.scene import make_scene, rotation_error_deg


def _points(scene_seed: int = 11) -> tuple[object, list[SurveyPoint]]:
    s = make_scene(scene_seed)
    pts = [
        SurveyPoint(n, (float(g[0]), float(g[1]), float(g[2])), (float(u[0]), float(u[1])), "")
        for n, g, u in zip(s.names, s.lla, s.picked_uv, strict=True)
    ]
    return s, pts


def test_recovers_camera_position_and_orientation() -> None:
    s = make_scene(11)
    _, pts = _points(11)
    res = solve_camera_pose(s.camera, pts)
    p = res.pose.position
    d = geodetic_to_enu(s.position, np.array([p.lat_deg, p.lon_deg, p.height_m]))
    assert np.linalg.norm(d) < 0.1
    assert rotation_error_deg(res.pose.r_enu_cam, s.r_enu_cam) < 0.05
    assert len(res.residuals) == len(pts)
    assert all(r.inlier for r in res.residuals)
    assert res.rms_px < 1.5
    # The metre residual is the landmark's distance from its observed ray: ~ px * range / f.
    for r in res.residuals:
        assert r.err_m == pytest.approx(r.err_px * r.range_m / s.camera.fx, rel=0.05, abs=1e-3)
    assert not res.warnings


def test_outlier_is_rejected_and_named() -> None:
    _, pts = _points(11)
    bad = pts[4]
    assert bad.uv_px is not None
    pts[4] = SurveyPoint(bad.name, bad.lla, (bad.uv_px[0] + 40.0, bad.uv_px[1] - 25.0), "")
    res = solve_camera_pose(make_scene(11).camera, pts)
    flagged = [r for r in res.residuals if not r.inlier]
    assert [r.name for r in flagged] == [bad.name]
    assert flagged[0].err_px > 40.0
    assert any(bad.name in w and "left out" in w for w in res.warnings)
    true = make_scene(11)
    p = res.pose.position
    d = geodetic_to_enu(true.position, np.array([p.lat_deg, p.lon_deg, p.height_m]))
    assert np.linalg.norm(d) < 0.1


def test_fewer_than_four_points() -> None:
    _, pts = _points(11)
    with pytest.raises(CalibrationError, match=r"need >= 4 surveyed points.*got 3.*add 1 more"):
        solve_camera_pose(make_scene(11).camera, pts[:3])


def test_points_without_pixels_do_not_count() -> None:
    _, pts = _points(11)
    hidden = [SurveyPoint(p.name, p.lla, None, "") for p in pts[3:]]
    with pytest.raises(CalibrationError, match="got 3"):
        solve_camera_pose(make_scene(11).camera, pts[:3] + hidden)


def test_collinear_points() -> None:
    s = make_scene(11)
    a, b = s.lla[0], s.lla[7]
    pts = []
    for i, t in enumerate(np.linspace(0.0, 1.0, 6)):
        lla = a + t * (b - a)
        pts.append(
            SurveyPoint(
                f"p{i}",
                (float(lla[0]), float(lla[1]), float(lla[2])),
                (100.0 + 50 * i, 300.0 + 7 * i),
                "",
            )
        )
    with pytest.raises(CalibrationError, match="collinear"):
        solve_camera_pose(s.camera, pts)


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def test_survey_csv_and_runway_roles(tmp_path: Path) -> None:
    thr = (35.1700, 128.9460, 10.0)
    # The far end 1200 m away on a true heading of 47 deg.
    end_lat, end_lon, end_h = pymap3d.aer2geodetic(47.0, 0.0, 1200.0, *thr)
    csv = _write(
        tmp_path / "survey.csv",
        "# surveyed 2026-12-01, RTK\n"
        "name,lat_deg,lon_deg,height_m,u_px,v_px,role\n"
        f"thr,{thr[0]},{thr[1]},{thr[2]},,,threshold\n"
        f"end,{end_lat},{end_lon},{end_h},,,runway_end\n"
        "light1,35.1701,128.9461,10.3,512.5,400.25,\n",
    )
    pts = load_survey(csv)
    assert [p.role for p in pts] == ["threshold", "runway_end", ""]
    assert pts[0].uv_px is None and pts[2].uv_px == (512.5, 400.25)
    rw = runway_from_survey(pts, RunwayOptions(glide_path_deg=3.5))
    assert rw.heading_deg == pytest.approx(47.0, abs=1e-6)
    assert rw.length_m == pytest.approx(1200.0, abs=1e-3)
    assert rw.glide_path_deg == 3.5
    assert rw.threshold.lat_deg == thr[0]
    moved = (35.1701, 128.9461, 10.5)
    over = runway_from_survey(pts, RunwayOptions(heading_deg=50.0, threshold_lla=moved))
    assert over.heading_deg == 50.0 and over.threshold.lat_deg == moved[0]
    far = (36.0, 128.9, 10.0)  # 90 km away: the runway_end row then gives a silly length
    with pytest.raises(CalibrationError, match="field 'length_m'"):
        runway_from_survey(pts, RunwayOptions(threshold_lla=far))


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("name,lat_deg,lon_deg,u_px,v_px\na,1,2,3,4\n", "no 'height_m' column"),
        ("name,lat_deg,lon_deg,height_m,u_px,v_px\na,north,2,3,4,5\n", "row 2: lat_deg must be"),
        ("name,lat_deg,lon_deg,height_m,u_px,v_px\na,95,2,3,4,5\n", "out of range"),
        ("name,lat_deg,lon_deg,height_m,u_px,v_px\na,1,2,3,4,\n", "v_px must be a number"),
        ("# only a comment\n", "empty"),
    ],
    ids=["no-height", "text-lat", "lat-range", "half-pixel", "empty"],
)
def test_bad_survey_csv(tmp_path: Path, text: str, needle: str) -> None:
    with pytest.raises(CalibrationError, match=needle):
        load_survey(_write(tmp_path / "s.csv", text))


def test_runway_needs_threshold_and_heading(tmp_path: Path) -> None:
    pts = [SurveyPoint("a", (1.0, 2.0, 3.0), (1.0, 1.0), "")]
    with pytest.raises(CalibrationError, match="no runway threshold"):
        runway_from_survey(pts, RunwayOptions())
    with pytest.raises(CalibrationError, match="no runway heading"):
        runway_from_survey(pts, RunwayOptions(threshold_lla=(1.0, 2.0, 3.0)))
