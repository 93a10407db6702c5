"""`POST /api/mark-range`: paper A over HTTP (an adapter: it reads request bodies).

One route, two bodies, chosen by Content-Type:
- `application/json`: the paper's inputs {x, y, altitude_m, pitch_deg, roll_deg, yaw_deg,
  approach_angle_deg, diameter_m} -> theta_deg, gr_m, sr_m, gr_prime_m, d1_m, d2_m.
- `multipart/form-data`: parts `image` (PNG or JPEG) and `camera` (OpenCV or ROS camera
  file), fields altitude_m, pitch_deg, roll_deg, yaw_deg, camera_tilt_deg,
  approach_angle_deg, diameter_m, exact (bool) -> the same keys plus `measurement` and, with
  exact, `exact`.

Bad input is 422 with {"detail": "<field>: <what was expected>"}; bodies above the limits are
413 (Content-Length and streamed bytes both counted); other content types are 415. The
station mounts it with `app.include_router(build_router())`.
"""

from __future__ import annotations

import asyncio
import math
import tempfile
from pathlib import Path
from typing import Annotated, Any

import cv2
import numpy as np
from fastapi import APIRouter, HTTPException, Request, status
from pydantic import BaseModel, ConfigDict, Field, ValidationError
from starlette.datastructures import UploadFile

from calibration.camera_file import CameraIntrinsics, load_camera
from calibration.errors import CalibrationError
from service.errors import InputError
from service.mark.attitude import Attitude
from service.mark.equations import DEFAULT_DIAMETER_M, solve_paper
from service.mark.image_ranging import range_from_image

DEFAULT_MAX_UPLOAD_BYTES = 8 << 20
DEFAULT_MAX_JSON_BYTES = 64 << 10
CAMERA_SUFFIXES = (".yaml", ".yml", ".xml", ".json")
MAX_FORM_FIELDS = 16
MAX_FORM_FILES = 2

Angle90 = Annotated[float, Field(gt=-90.0, lt=90.0, description="degrees, in (-90, 90)")]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class _Attitude(_Model):
    altitude_m: Annotated[float, Field(gt=0.0, le=1e5, description="altitude above the mark, m")]
    pitch_deg: Annotated[float, Field(gt=-90.0, lt=90.0, description="pitch alpha, deg")] = 0.0
    roll_deg: Annotated[float, Field(gt=-90.0, lt=90.0, description="roll beta, deg")] = 0.0
    yaw_deg: Annotated[
        float, Field(gt=-90.0, lt=90.0, description="yaw delta from the runway axis, deg")
    ] = 0.0
    approach_angle_deg: Annotated[
        float, Field(gt=-90.0, lt=90.0, description="runway approach angle psi, deg")
    ] = 0.0
    diameter_m: Annotated[float, Field(gt=0.0, le=1000.0, description="mark diameter D, m")] = (
        DEFAULT_DIAMETER_M
    )


class MarkRangeRequest(_Attitude):
    """Paper A's inputs: the ellipse extents (one image unit for both) and the attitude."""

    x: Annotated[float, Field(gt=0.0, description="ellipse extent across the image (x')")]
    y: Annotated[float, Field(gt=0.0, description="ellipse extent along the line of sight (y'')")]


class MarkRangeImageFields(_Attitude):
    """The non-file fields of the multipart form."""

    camera_tilt_deg: Annotated[
        float, Field(ge=-90.0, le=90.0, description="camera mount tilt below the nose, deg")
    ] = 0.0
    exact: Annotated[bool, Field(description="also solve the full camera model")] = False


class MeasurementBody(_Model):
    x_px: float
    y_px: float
    major_px: float
    minor_px: float
    angle_deg: float
    centre_u_px: float
    centre_v_px: float
    quality: float
    fit_rms_px: float
    contrast: float


class ExactBody(_Model):
    theta_deg: float
    gr_m: float
    sr_m: float
    gr_prime_m: float
    d1_m: float
    d2_m: float
    approach_angle_deg: float
    bearing_deg: float
    forward_m: float
    right_m: float
    diameter_at_altitude_m: float
    altitude_from_diameter_m: float | None
    circle_rms_m: float


class MarkRangeResponse(_Model):
    """Paper A's answer (eqs. (13)-(18)); for an image also the measurement and the exact
    camera-model solution."""

    theta_deg: float
    gr_m: float
    sr_m: float
    gr_prime_m: float
    d1_m: float
    d2_m: float
    measurement: MeasurementBody | None = None
    exact: ExactBody | None = None


def _form_schema() -> dict[str, Any]:
    schema = MarkRangeImageFields.model_json_schema()
    props = dict(schema.get("properties", {}))
    props["image"] = {"type": "string", "format": "binary", "description": "image file"}
    props["camera"] = {"type": "string", "format": "binary", "description": "camera file"}
    return {
        "type": "object",
        "properties": props,
        "required": ["image", "camera", *schema.get("required", [])],
    }


def _validation_detail(exc: ValidationError) -> str:
    parts = []
    for err in exc.errors(include_url=False, include_context=False, include_input=False):
        loc = ".".join(str(x) for x in err["loc"]) or "body"
        parts.append(f"{loc}: {err['msg']}")
    return "; ".join(parts)


def _unprocessable(message: str) -> HTTPException:
    return HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, message)


async def _read_limited(request: Request, limit: int) -> bytes:
    declared = request.headers.get("content-length")
    if declared is not None:
        try:
            too_big = int(declared) > limit
        except ValueError as exc:
            raise HTTPException(
                status.HTTP_400_BAD_REQUEST, "Content-Length is not a number"
            ) from exc
        if too_big:
            raise HTTPException(
                status.HTTP_413_CONTENT_TOO_LARGE, f"request body larger than {limit} bytes"
            )
    chunks: list[bytes] = []
    total = 0
    async for chunk in request.stream():
        total += len(chunk)
        if total > limit:
            raise HTTPException(
                status.HTTP_413_CONTENT_TOO_LARGE, f"request body larger than {limit} bytes"
            )
        chunks.append(chunk)
    return b"".join(chunks)


def _solve_json(body: bytes) -> MarkRangeResponse:
    try:
        req = MarkRangeRequest.model_validate_json(body or b"null")
    except ValidationError as exc:
        raise _unprocessable(_validation_detail(exc)) from exc
    sol = solve_paper(
        req.x,
        req.y,
        req.altitude_m,
        pitch_rad=math.radians(req.pitch_deg),
        roll_rad=math.radians(req.roll_deg),
        yaw_rad=math.radians(req.yaw_deg),
        approach_angle_rad=math.radians(req.approach_angle_deg),
        diameter_m=req.diameter_m,
    )
    return MarkRangeResponse(**sol.as_edge_dict())


def _load_uploaded_camera(data: bytes, filename: str | None) -> CameraIntrinsics:
    suffix = Path(filename or "").suffix.lower()
    if suffix not in CAMERA_SUFFIXES:
        suffix = ".yaml"
    with tempfile.TemporaryDirectory(prefix="mark-camera-") as tmp:
        path = Path(tmp) / f"camera{suffix}"
        path.write_bytes(data)
        try:
            return load_camera(path)
        except (ValueError, TypeError, KeyError, cv2.error) as exc:  # untrusted upload
            raise InputError("camera: the uploaded file is not a usable camera file") from exc
        except CalibrationError as exc:
            # the temporary path means nothing to the client
            raise InputError(f"camera: {str(exc).replace(str(path), 'the uploaded file')}") from exc


PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
JPEG_SOI = b"\xff\xd8"
# JPEG start-of-frame markers (C0-CF without DHT C4, JPG C8, DAC CC) carry the image size
JPEG_SOF_MARKERS = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}
JPEG_STANDALONE_MARKERS = frozenset({0x01, *range(0xD0, 0xD9)})
JPEG_SOS = 0xDA


def image_size_from_header(data: bytes) -> tuple[int, int] | None:
    """(width, height) from a PNG or JPEG header, without decoding; None for anything else.

    Checked against the camera file before decoding, so a small compressed upload cannot make
    the decoder allocate a huge image.
    """
    if data.startswith(PNG_SIGNATURE) and len(data) >= 24 and data[12:16] == b"IHDR":
        return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    if not data.startswith(JPEG_SOI):
        return None
    i = 2
    while i + 4 <= len(data):
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker in JPEG_STANDALONE_MARKERS:
            i += 2
            continue
        length = int.from_bytes(data[i + 2 : i + 4], "big")
        if marker in JPEG_SOF_MARKERS and i + 9 <= len(data):
            height = int.from_bytes(data[i + 5 : i + 7], "big")
            width = int.from_bytes(data[i + 7 : i + 9], "big")
            return width, height
        if marker == JPEG_SOS or length < 2:
            return None
        i += 2 + length
    return None


def _solve_image(
    image_bytes: bytes, camera_bytes: bytes, camera_name: str | None, f: MarkRangeImageFields
) -> MarkRangeResponse:
    cam = _load_uploaded_camera(camera_bytes, camera_name)
    size = image_size_from_header(image_bytes)
    if size is None:
        raise InputError("image: expected a PNG or JPEG file")
    if size != cam.image_size_wh:
        cw, ch = cam.image_size_wh
        raise InputError(
            f"the camera file is for {cw}x{ch} images but the image is {size[0]}x{size[1]}: "
            "use the camera file calibrated for this camera and resolution"
        )
    img = cv2.imdecode(np.frombuffer(image_bytes, dtype=np.uint8), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise InputError("image: cannot decode the upload as a PNG or JPEG image")
    att = Attitude(
        math.radians(f.pitch_deg),
        math.radians(f.roll_deg),
        math.radians(f.yaw_deg),
        math.radians(f.camera_tilt_deg),
    )
    result = range_from_image(
        np.asarray(img),
        cam,
        att,
        f.altitude_m,
        approach_angle_rad=math.radians(f.approach_angle_deg),
        diameter_m=f.diameter_m,
        exact=f.exact,
    )
    return MarkRangeResponse.model_validate(result.as_edge_dict())


async def _solve_multipart(request: Request, body: bytes) -> MarkRangeResponse:
    async def replay() -> dict[str, Any]:
        return {"type": "http.request", "body": body, "more_body": False}

    try:
        form = await Request(request.scope, replay).form(
            max_files=MAX_FORM_FILES, max_fields=MAX_FORM_FIELDS
        )
    except HTTPException:
        raise
    except Exception as exc:  # multipart parse errors: report, do not crash
        raise _unprocessable(f"body: not a valid multipart form ({exc})") from exc
    try:
        files: dict[str, UploadFile] = {}
        fields: dict[str, str] = {}
        for key, value in form.multi_items():
            if isinstance(value, UploadFile):
                files[key] = value
            else:
                fields[key] = value
        for name in ("image", "camera"):
            if name not in files:
                raise _unprocessable(f"{name}: a file part named '{name}' is required")
        unknown = set(files) - {"image", "camera"}
        if unknown:
            raise _unprocessable(f"{sorted(unknown)[0]}: unexpected file part")
        try:
            parsed = MarkRangeImageFields.model_validate(fields)
        except ValidationError as exc:
            raise _unprocessable(_validation_detail(exc)) from exc
        image_bytes = await files["image"].read()
        camera_bytes = await files["camera"].read()
        camera_name = files["camera"].filename
    finally:
        await form.close()
    try:
        return await asyncio.to_thread(_solve_image, image_bytes, camera_bytes, camera_name, parsed)
    except InputError as exc:
        raise _unprocessable(str(exc)) from exc


def build_router(
    max_upload_bytes: int = DEFAULT_MAX_UPLOAD_BYTES, max_json_bytes: int = DEFAULT_MAX_JSON_BYTES
) -> APIRouter:
    """The paper A route; limits in bytes for multipart uploads and JSON bodies."""
    r = APIRouter()
    errors: dict[int | str, dict[str, Any]] = {
        413: {"description": "request body too large"},
        415: {"description": "neither application/json nor multipart/form-data"},
        422: {"description": "bad input: the detail names the field and what was expected"},
    }

    @r.post(
        "/api/mark-range",
        response_model=MarkRangeResponse,
        responses=errors,
        tags=["mark"],
        openapi_extra={
            "requestBody": {
                "required": True,
                "content": {
                    "application/json": {"schema": MarkRangeRequest.model_json_schema()},
                    "multipart/form-data": {"schema": _form_schema()},
                },
            }
        },
    )
    async def mark_range(request: Request) -> MarkRangeResponse:
        """Paper A: angle, ground and slant range to the circular mark, from the ellipse
        extents (JSON) or from an image and its camera file (multipart)."""
        ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
        if ctype == "application/json":
            body = await _read_limited(request, max_json_bytes)
            try:
                return _solve_json(body)
            except InputError as exc:
                raise _unprocessable(str(exc)) from exc
        if ctype == "multipart/form-data":
            body = await _read_limited(request, max_upload_bytes)
            return await _solve_multipart(request, body)
        raise HTTPException(
            status.HTTP_415_UNSUPPORTED_MEDIA_TYPE,
            f"Content-Type must be application/json or multipart/form-data, got {ctype or 'none'}",
        )

    return r
