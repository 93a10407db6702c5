"""Station frames: camera <-> ENU <-> geodetic <-> runway round trips."""

from pathlib import Path

import numpy as np
import pytest

from calibration.errors import StationFileError
from calibration.station import (
    CameraPose,
    GeodeticPoint,
    Runway,
    Station,
    camera_angles_deg,
    camera_to_geodetic,
    camera_to_runway,
    camera_up,
    geodetic_to_camera,
    load_station,
    rotation_enu_from_camera,
    runway_to_camera,
    save_station,
)


def _station() -> Station:
    r = rotation_enu_from_camera(azimuth_deg=185.0, elevation_deg=2.0, roll_deg=0.5)
    return Station(
        camera_pose=CameraPose(
            position=GeodeticPoint(lat_deg=35.1, lon_deg=129.0, height_m=12.0),
            rotation_enu_from_camera=r.tolist(),
        ),
        runway=Runway(
            threshold=GeodeticPoint(lat_deg=35.1002, lon_deg=129.0003, height_m=10.0),
            heading_deg=5.0,
        ),
    )


@pytest.mark.parametrize("angles", [(0, 0, 0), (185, 2, 0.5), (90, -10, -3), (359, 30, 10)])
def test_angles_round_trip(angles: tuple[float, float, float]) -> None:
    r = rotation_enu_from_camera(*angles)
    assert np.allclose(r.T @ r, np.eye(3))
    assert np.linalg.det(r) == pytest.approx(1.0)
    back = camera_angles_deg(r)
    assert np.allclose(back, angles, atol=1e-9)


def test_axis_convention() -> None:
    r = rotation_enu_from_camera(0.0, 0.0, 0.0)  # looking north, level
    assert np.allclose(r[:, 0], [1, 0, 0])  # camera x (right) = east
    assert np.allclose(r[:, 1], [0, 0, -1])  # camera y (down) = down
    assert np.allclose(r[:, 2], [0, 1, 0])  # camera z (forward) = north


@pytest.mark.parametrize(
    ("pitch_deg", "roll_deg"), [(0.0, 0.0), (2.0, 0.0), (9.0, 0.0), (3.0, 4.0)]
)
def test_camera_up_is_the_vertical_in_the_camera_frame(pitch_deg: float, roll_deg: float) -> None:
    pose = CameraPose(
        position=GeodeticPoint(lat_deg=35.0, lon_deg=127.0, height_m=5.0),
        rotation_enu_from_camera=rotation_enu_from_camera(230.0, pitch_deg, roll_deg).tolist(),
    )
    up = np.array(camera_up(pose))
    p, r = np.radians(pitch_deg), np.radians(roll_deg)
    # pitched up by p: up leans towards the optical axis by sin p; a roll r turning the
    # image's right side down turns the camera's x axis down, so up has -cos p sin r on x
    assert up == pytest.approx(
        [-np.cos(p) * np.sin(r), -np.cos(p) * np.cos(r), np.sin(p)], abs=1e-12
    )


def test_frame_round_trips() -> None:
    st = _station()
    p = np.array([[12.0, -80.0, 2400.0], [1.0, 2.0, 300.0]])
    assert np.allclose(geodetic_to_camera(st, camera_to_geodetic(st, p)), p, atol=1e-6)
    assert np.allclose(runway_to_camera(st, camera_to_runway(st, p)), p, atol=1e-6)


def test_file_round_trip_and_errors(tmp_path: Path) -> None:
    path = tmp_path / "station.yaml"
    save_station(path, _station())
    assert load_station(path) == _station()
    path.write_text("camera_pose: {position: {lat_deg: 95, lon_deg: 0, height_m: 0}}\n")
    with pytest.raises(StationFileError, match="lat_deg"):
        load_station(path)
