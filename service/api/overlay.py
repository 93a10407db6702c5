"""The video overlay of the MJPEG stream and its JPEG encoding (pure array operations).

Drawn as in paper B Fig. 10: the detected wing line (left-most to right-most tip) in red; plus
the search gate, the range and the status. A banner across the top turns red with the reason
whenever the guidance is invalid, so a still image can never be mistaken for a valid track.
"""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from service.api.schemas import Track

BGR_RED = (0, 0, 255)
BGR_GREEN = (60, 200, 60)
BGR_AMBER = (0, 190, 255)
BGR_WHITE = (255, 255, 255)
BGR_BLACK = (0, 0, 0)

UInt8Image = npt.NDArray[np.uint8]


def _text(
    img: UInt8Image, text: str, org: tuple[int, int], scale: float, color: tuple[int, int, int]
) -> None:
    th = max(1, round(2 * scale))
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, BGR_BLACK, th + 2, cv2.LINE_AA)
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, color, th, cv2.LINE_AA)


def draw_overlay(image: UInt8Image, track: Track, max_width_px: int) -> UInt8Image:
    """A new BGR image (scaled to at most max_width_px wide) with the overlay drawn on it."""
    img = image if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    h, w = img.shape[:2]
    s = min(1.0, max_width_px / float(w))
    if s < 1.0:
        img = cv2.resize(img, (round(w * s), round(h * s)), interpolation=cv2.INTER_AREA)
    else:
        img = img.copy()
    out: UInt8Image = np.ascontiguousarray(img, dtype=np.uint8)
    fs = max(0.45, out.shape[1] / 1600.0)

    if track.gate_xyxy is not None:
        x0, y0, x1, y1 = (round(v * s) for v in track.gate_xyxy)
        cv2.rectangle(out, (x0, y0), (x1, y1), BGR_AMBER, 1, cv2.LINE_AA)
    m = track.measurement
    if m is not None:
        (u0, v0), (u1, v1) = m.tips_uv
        shift = 4  # sub-pixel drawing: coordinates in 1/16 px
        p0 = (round(u0 * s * 16), round(v0 * s * 16))
        p1 = (round(u1 * s * 16), round(v1 * s * 16))
        cv2.line(out, p0, p1, BGR_RED, 2, cv2.LINE_AA, shift)
        for p in (p0, p1):
            cv2.circle(out, p, 5 * 16, BGR_RED, 1, cv2.LINE_AA, shift)
        label = f"{m.span_px:.1f} px"
        _text(out, label, (round(u1 * s) + 8, round(v1 * s) - 8), 0.8 * fs, BGR_RED)

    bar_h = round(34 * fs / 0.8)
    colour = BGR_GREEN if track.valid else BGR_RED
    cv2.rectangle(out, (0, 0), (out.shape[1], bar_h), colour, -1)
    status = "VALID" if track.valid else f"INVALID: {track.invalid_reason or track.status}"
    _text(out, status, (8, round(bar_h * 0.72)), fs, BGR_WHITE)
    rng = "range --" if track.range_m is None else f"range {track.range_m:,.0f} m"
    pl = (
        ""
        if track.protection_level_m is None
        else f"  PL {track.protection_level_m:.1f} m / AL {track.alert_limit_m:.0f} m"
    )
    line = f"{rng}  {track.status}{pl}  #{track.seq if track.seq is not None else '-'}"
    _text(out, line, (8, out.shape[0] - 10), 0.85 * fs, BGR_WHITE)
    return out


def encode_jpeg(image: UInt8Image, quality: int) -> bytes:
    ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError("JPEG encoding failed")
    return bytes(buf.tobytes())


def placeholder_image(width_px: int, height_px: int) -> UInt8Image:
    """Shown before the first frame (or with no camera): dark grey."""
    return np.full((height_px, width_px, 3), 40, dtype=np.uint8)
