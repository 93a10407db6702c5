"""Camera files: OpenCV FileStorage (YAML, XML, JSON) and ROS `camera_info` YAML.

Both formats hold the same pinhole model: a 3x3 camera matrix K (pixels), distortion
coefficients in OpenCV's order (k1, k2, p1, p2[, k3[, k4, k5, k6[, s1..s4[, tx, ty]]]]) and
the image size. `load_camera` reads either; `save_opencv_camera` / `save_ros_camera` write them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
import yaml

from calibration.errors import CameraFileError

FloatArray = npt.NDArray[np.float64]

VALID_DISTORTION_LENGTHS = (0, 4, 5, 8, 12, 14)


@dataclass(frozen=True, slots=True)
class CameraIntrinsics:
    """A calibrated pinhole camera.

    camera_matrix: (3, 3) float64, [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] in pixels.
    dist_coeffs: (N,) float64 in OpenCV order, N in VALID_DISTORTION_LENGTHS.
    image_size_wh: (width, height) in pixels.
    """

    camera_matrix: FloatArray
    dist_coeffs: FloatArray
    image_size_wh: tuple[int, int]

    def __post_init__(self) -> None:
        validate_intrinsics(self.camera_matrix, self.dist_coeffs, self.image_size_wh)

    @property
    def fx(self) -> float:
        return float(self.camera_matrix[0, 0])

    @property
    def fy(self) -> float:
        return float(self.camera_matrix[1, 1])

    @property
    def cx(self) -> float:
        return float(self.camera_matrix[0, 2])

    @property
    def cy(self) -> float:
        return float(self.camera_matrix[1, 2])

    @property
    def hfov_deg(self) -> float:
        """Horizontal field of view of the undistorted pinhole, 2 atan(W / (2 fx))."""
        return math.degrees(2.0 * math.atan(self.image_size_wh[0] / (2.0 * self.fx)))

    @property
    def vfov_deg(self) -> float:
        return math.degrees(2.0 * math.atan(self.image_size_wh[1] / (2.0 * self.fy)))

    @classmethod
    def from_fov(
        cls, width_px: int, height_px: int, hfov_deg: float, dist_coeffs: FloatArray | None = None
    ) -> CameraIntrinsics:
        """Square pixels, principal point at the image centre, f = W / (2 tan(HFOV / 2))."""
        if not 0.0 < hfov_deg < 180.0:
            raise CameraFileError(f"hfov_deg must be in (0, 180), got {hfov_deg}")
        f_px = width_px / (2.0 * math.tan(math.radians(hfov_deg) / 2.0))
        k = np.array(
            [[f_px, 0.0, (width_px - 1) / 2.0], [0.0, f_px, (height_px - 1) / 2.0], [0, 0, 1.0]]
        )
        dist = np.zeros(5) if dist_coeffs is None else np.asarray(dist_coeffs, dtype=np.float64)
        return cls(k, dist, (int(width_px), int(height_px)))


def validate_intrinsics(
    camera_matrix: FloatArray, dist_coeffs: FloatArray, image_size_wh: tuple[int, int]
) -> None:
    """Raise CameraFileError naming the first field that is not a usable pinhole model."""
    k = np.asarray(camera_matrix)
    if k.shape != (3, 3) or not np.all(np.isfinite(k)):
        raise CameraFileError(f"camera_matrix must be a finite 3x3 matrix, got shape {k.shape}")
    if not (k[0, 0] > 0 and k[1, 1] > 0):
        raise CameraFileError(
            f"camera_matrix focal lengths must be > 0, got fx={k[0, 0]}, fy={k[1, 1]}"
        )
    if not np.allclose(k[2], [0.0, 0.0, 1.0]) or k[1, 0] != 0.0:
        raise CameraFileError(f"camera_matrix last row must be [0, 0, 1], got {k[2].tolist()}")
    d = np.asarray(dist_coeffs)
    if d.ndim != 1 or d.size not in VALID_DISTORTION_LENGTHS or not np.all(np.isfinite(d)):
        raise CameraFileError(
            f"distortion_coefficients must be {VALID_DISTORTION_LENGTHS} finite numbers, "
            f"got {d.size}"
        )
    w, h = image_size_wh
    if w <= 0 or h <= 0:
        raise CameraFileError(f"image_width and image_height must be > 0, got {w}x{h}")
    if not (0.0 <= k[0, 2] <= w and 0.0 <= k[1, 2] <= h):
        raise CameraFileError(
            f"principal point ({k[0, 2]}, {k[1, 2]}) lies outside the {w}x{h} image"
        )


def load_camera(path: str | Path) -> CameraIntrinsics:
    """Read an OpenCV FileStorage (YAML/XML/JSON) or ROS camera_info YAML camera file."""
    p = Path(path)
    if not p.is_file():
        raise CameraFileError(f"camera file not found: {p}")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise CameraFileError(f"camera file {p} is not readable text: {exc}") from exc
    if "!!opencv-matrix" in text or p.suffix.lower() in (".xml", ".json"):
        return _load_opencv(p)
    return _load_ros(p, text)


def _load_opencv(p: Path) -> CameraIntrinsics:
    try:
        fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)
    except cv2.error as exc:
        raise CameraFileError(f"camera file {p} is not a valid OpenCV FileStorage file") from exc
    try:
        if not fs.isOpened():
            raise CameraFileError(f"camera file {p} could not be opened by OpenCV FileStorage")
        k = _node_matrix(fs, "camera_matrix", p)
        d = _node_matrix(fs, "distortion_coefficients", p)
        w = _node_int(fs, "image_width", p)
        h = _node_int(fs, "image_height", p)
    finally:
        fs.release()
    return CameraIntrinsics(k.astype(np.float64), d.reshape(-1).astype(np.float64), (w, h))


def _node_matrix(fs: Any, key: str, p: Path) -> FloatArray:
    node = fs.getNode(key)
    if node.empty():
        raise CameraFileError(f"camera file {p} has no '{key}'")
    try:
        mat = node.mat()
    except cv2.error as exc:
        raise CameraFileError(f"camera file {p}: '{key}' is not a matrix") from exc
    if mat is None:
        raise CameraFileError(f"camera file {p}: '{key}' is not a matrix")
    return np.asarray(mat, dtype=np.float64)


def _node_int(fs: Any, key: str, p: Path) -> int:
    node = fs.getNode(key)
    if node.empty() or not node.isInt():
        raise CameraFileError(f"camera file {p} needs an integer '{key}'")
    return int(node.real())


def _load_ros(p: Path, text: str) -> CameraIntrinsics:
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise CameraFileError(f"camera file {p} is neither OpenCV FileStorage nor YAML") from exc
    if not isinstance(doc, dict) or "camera_matrix" not in doc:
        raise CameraFileError(
            f"camera file {p} has no 'camera_matrix': expected an OpenCV FileStorage "
            "file or a ROS camera_info YAML"
        )
    k = _ros_matrix(doc, "camera_matrix", (3, 3), p)
    dist_node = doc.get("distortion_coefficients", {"data": []})
    d = np.asarray(_ros_data(dist_node, "distortion_coefficients", p), dtype=np.float64)
    w, h = doc.get("image_width"), doc.get("image_height")
    if not isinstance(w, int) or not isinstance(h, int):
        raise CameraFileError(f"camera file {p} needs integer 'image_width' and 'image_height'")
    model = doc.get("distortion_model", "plumb_bob")
    if model not in ("plumb_bob", "rational_polynomial"):
        raise CameraFileError(
            f"camera file {p}: distortion_model must be plumb_bob or rational_polynomial, "
            f"got {model!r}"
        )
    return CameraIntrinsics(k, d.reshape(-1), (w, h))


def _ros_data(node: Any, key: str, p: Path) -> list[float]:
    data = node.get("data") if isinstance(node, dict) else None
    if not isinstance(data, list) or not all(isinstance(v, int | float) for v in data):
        raise CameraFileError(f"camera file {p}: '{key}.data' must be a list of numbers")
    return [float(v) for v in data]


def _ros_matrix(doc: dict[str, Any], key: str, shape: tuple[int, int], p: Path) -> FloatArray:
    data = _ros_data(doc[key], key, p)
    if len(data) != shape[0] * shape[1]:
        raise CameraFileError(
            f"camera file {p}: '{key}' needs {shape[0] * shape[1]} numbers, got {len(data)}"
        )
    return np.asarray(data, dtype=np.float64).reshape(shape)


def save_opencv_camera(path: str | Path, cam: CameraIntrinsics) -> None:
    """Write OpenCV FileStorage (format from the suffix: .yaml/.yml, .xml, .json)."""
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    try:
        fs.write("image_width", int(cam.image_size_wh[0]))
        fs.write("image_height", int(cam.image_size_wh[1]))
        fs.write("camera_matrix", cam.camera_matrix)
        fs.write("distortion_coefficients", cam.dist_coeffs.reshape(1, -1))
    finally:
        fs.release()


def save_ros_camera(path: str | Path, cam: CameraIntrinsics, camera_name: str = "camera") -> None:
    """Write a ROS camera_info YAML (plumb_bob for <= 5 coefficients, else rational)."""
    d = list(cam.dist_coeffs.tolist())
    model = "plumb_bob" if len(d) <= 5 else "rational_polynomial"
    k = cam.camera_matrix
    proj = np.hstack([k, np.zeros((3, 1))])
    doc = {
        "image_width": int(cam.image_size_wh[0]),
        "image_height": int(cam.image_size_wh[1]),
        "camera_name": camera_name,
        "camera_matrix": {"rows": 3, "cols": 3, "data": k.reshape(-1).tolist()},
        "distortion_model": model,
        "distortion_coefficients": {"rows": 1, "cols": len(d), "data": d},
        "rectification_matrix": {"rows": 3, "cols": 3, "data": np.eye(3).reshape(-1).tolist()},
        "projection_matrix": {"rows": 3, "cols": 4, "data": proj.reshape(-1).tolist()},
    }
    Path(path).write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")


def save_opencv_camera_with_notes(
    path: str | Path, cam: CameraIntrinsics, notes: dict[str, str | float | int]
) -> None:
    """save_opencv_camera plus extra scalar keys (e.g. the board SPEC and RMS) that the
    loader ignores and plain cv2.FileStorage reads with getNode(key)."""
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    try:
        fs.write("image_width", int(cam.image_size_wh[0]))
        fs.write("image_height", int(cam.image_size_wh[1]))
        fs.write("camera_matrix", cam.camera_matrix)
        fs.write("distortion_coefficients", cam.dist_coeffs.reshape(1, -1))
        for key, value in notes.items():
            fs.write(key, float(value) if isinstance(value, float) else value)
    finally:
        fs.release()


def read_camera_note(path: str | Path, key: str) -> str | None:
    """A string note written by save_opencv_camera_with_notes, or None (also for ROS files)."""
    p = Path(path)
    if not p.is_file():
        return None
    text = p.read_text(encoding="utf-8", errors="ignore")
    if "!!opencv-matrix" not in text and p.suffix.lower() not in (".xml", ".json"):
        return None
    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)
    try:
        node = fs.getNode(key)
        return None if node.empty() or not node.isString() else str(node.string())
    finally:
        fs.release()
