"""Selective background update by the aircraft's shape (paper B section 2.1, step 1).

The background must not absorb the tracked aircraft. Keeping (or Coons-filling) its whole box
leaves what the fill gets wrong, the cloud behind it, as residuals next to the wing tips,
where they lengthen the measured span. Here only the pixels a fixed-wing aircraft can cover
(aircraft_region) and that differ from the background in its own sign keep the old value
(keep_region); the rest of the box follows the frame like the sky around it.
"""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from service.vision.background import BackgroundModel, BoxXYXY, U8Array, gradient_magnitude

FloatArray = npt.NDArray[np.float64]

# Where a fixed-wing aircraft can be, as fractions of its span (aircraft_region): the wing
# line's half thickness (at least AIRCRAFT_MIN_HALF_THICK_PX), the body's half width and its
# extent above (fin) and below (gear, prop disc) the wing line; grown by a skirt (pixels).
AIRCRAFT_WING_HALF_THICK = 0.05
AIRCRAFT_MIN_HALF_THICK_PX = 2.5
AIRCRAFT_BODY_HALF_WIDTH = 0.22
AIRCRAFT_BODY_UP = 0.4
AIRCRAFT_BODY_DOWN = 0.3
AIRCRAFT_SKIRT_PX = 3.0
# keep_region: a region pixel is the aircraft's when it differs from the background in the
# aircraft's sign by more than KEEP_K_SIGMA noise and KEEP_MIN_DN grey levels; skirt, px.
KEEP_K_SIGMA = 3.0
KEEP_MIN_DN = 3.0
KEEP_SKIRT_PX = 2


def aircraft_region(
    box: BoxXYXY, centre_uv: FloatArray, axis_uv: FloatArray, span_px: float
) -> npt.NDArray[np.bool_]:
    """(y1 - y0, x1 - x0) mask of where a fixed-wing aircraft of span_px can be in the box.

    The wing line from tip to tip (axis_uv: (2,) unit vector along it, centre_uv: (2,) the
    tip midpoint, frame pixels), AIRCRAFT_WING_HALF_THICK of the span thick (at least
    AIRCRAFT_MIN_HALF_THICK_PX), and the body around the midpoint (fuselage, fin, gear, prop
    disc): AIRCRAFT_BODY_HALF_WIDTH of the span to either side, from AIRCRAFT_BODY_UP above
    the wing line to AIRCRAFT_BODY_DOWN below it; everything grown by AIRCRAFT_SKIRT_PX.
    """
    x0, y0, x1, y1 = box
    uu, vv = np.meshgrid(np.arange(x0, x1) + 0.0, np.arange(y0, y1) + 0.0)
    du, dv = uu - float(centre_uv[0]), vv - float(centre_uv[1])
    ax, ay = float(axis_uv[0]), float(axis_uv[1])
    s = du * ax + dv * ay  # along the wing
    t = -du * ay + dv * ax  # across it, + = down in the image for a level wing
    if ax < 0:
        t = -t
    g = AIRCRAFT_SKIRT_PX
    half_thick = max(AIRCRAFT_MIN_HALF_THICK_PX, AIRCRAFT_WING_HALF_THICK * span_px) + g
    wing = (np.abs(s) <= 0.5 * span_px + g) & (np.abs(t) <= half_thick)
    body = (np.abs(s) <= AIRCRAFT_BODY_HALF_WIDTH * span_px + g) & (
        (t >= -AIRCRAFT_BODY_UP * span_px - g) & (t <= AIRCRAFT_BODY_DOWN * span_px + g)
    )
    return np.asarray(wing | body, dtype=np.bool_)


def keep_region(
    new: BackgroundModel,
    old: BackgroundModel,
    gray: U8Array,
    box: BoxXYXY,
    region: npt.NDArray[np.bool_],
) -> BackgroundModel:
    """new with the old background restored where the aircraft is, inside the box.

    The selective update by the aircraft's shape: region ((h, w), the box's pixels the
    aircraft can cover) keeps the old value only where the frame differs from it in the
    aircraft's own sign (the sign of the summed difference over the region) by more than
    KEEP_K_SIGMA noise (at least KEEP_MIN_DN grey levels), grown by KEEP_SKIRT_PX. The rest
    follows the frame like the sky around it, so what a fill leaves (cloud texture) does not
    build up next to the wing tips, and a ghost of the aircraft (the opposite sign) heals.
    new is not modified; its gradient is re-taken around the box.
    """
    x0, y0, x1, y1 = box
    old_box = old.mean[y0:y1, x0:x1]
    d = gray[y0:y1, x0:x1].astype(np.float32) - old_box
    sign = 1.0 if float(d[region].sum()) >= 0 else -1.0
    thr = max(KEEP_K_SIGMA * old.noise_sigma, KEEP_MIN_DN)
    k = 2 * KEEP_SKIRT_PX + 1
    body = cv2.dilate((sign * d > thr).astype(np.uint8), np.ones((k, k), np.uint8)) > 0
    keep = region & body
    mean = new.mean.copy()
    mean[y0:y1, x0:x1][keep] = old_box[keep]
    edge = None
    if new.edge is not None:
        edge = new.edge.copy()
        h, w = mean.shape
        a0, b0, a1, b1 = max(0, x0 - 3), max(0, y0 - 3), min(w, x1 + 3), min(h, y1 + 3)
        local = gradient_magnitude(mean[b0:b1, a0:a1])
        edge[y0:y1, x0:x1] = local[y0 - b0 : y1 - b0, x0 - a0 : x1 - a0]
    return BackgroundModel(mean, new.noise_sigma, new.frames_since_update, edge)
