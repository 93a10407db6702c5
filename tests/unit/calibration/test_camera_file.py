"""Camera files: OpenCV FileStorage and ROS camera_info round trips and bad input."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from calibration.camera_file import (
    CameraIntrinsics,
    load_camera,
    save_opencv_camera,
    save_ros_camera,
)
from calibration.errors import CameraFileError


def _camera() -> CameraIntrinsics:
    k = np.array([[3630.5, 0.0, 641.2], [0.0, 3628.1, 359.7], [0.0, 0.0, 1.0]])
    return CameraIntrinsics(k, np.array([-0.12, 0.05, 1e-4, -2e-4, 0.01]), (1280, 720))


@pytest.mark.parametrize("suffix", [".yaml", ".xml", ".json"])
def test_opencv_round_trip(tmp_path: Path, suffix: str) -> None:
    path = tmp_path / f"camera{suffix}"
    save_opencv_camera(path, _camera())
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    assert np.allclose(fs.getNode("camera_matrix").mat(), _camera().camera_matrix)
    fs.release()
    cam = load_camera(path)
    assert np.allclose(cam.camera_matrix, _camera().camera_matrix)
    assert np.allclose(cam.dist_coeffs, _camera().dist_coeffs)
    assert cam.image_size_wh == (1280, 720)


def test_ros_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "camera_info.yaml"
    save_ros_camera(path, _camera())
    cam = load_camera(path)
    assert np.allclose(cam.camera_matrix, _camera().camera_matrix)
    assert np.allclose(cam.dist_coeffs, _camera().dist_coeffs)


def test_fov_constructor() -> None:
    cam = CameraIntrinsics.from_fov(1280, 720, 20.0)
    assert cam.hfov_deg == pytest.approx(20.0, abs=1e-9)
    assert cam.fx == pytest.approx(1280 / (2 * np.tan(np.radians(10.0))))


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("image_width: 10\n", "camera_matrix"),
        ("camera_matrix: {data: [1, 2]}\nimage_width: 1\nimage_height: 1\n", "needs 9"),
        ("key: [unclosed", "neither"),
        (
            "camera_matrix: {data: [0,0,1,0,0,1,0,0,1]}\nimage_width: 4\nimage_height: 4\n",
            "focal lengths",
        ),
    ],
    ids=["no-matrix", "short-matrix", "garbage", "zero-focal"],
)
def test_malformed_files_name_the_problem(tmp_path: Path, text: str, needle: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(CameraFileError, match=needle):
        load_camera(path)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(CameraFileError, match="not found"):
        load_camera(tmp_path / "nope.yaml")
