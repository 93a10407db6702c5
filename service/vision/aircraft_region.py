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
# aircraft's sign by more than KEEP_K_SIGMA noise and KEEP_MIN_DN grey levels, and by more
# than KEEP_FRACTION of the 90th percentile of the region's pixels above that (the aircraft's
# own contrast); skirt, px.
# KEEP_FRACTION (session 12): without it a stale background latched onto the tips in front of
# drifting cloud. A kept pixel holds its old value for as long as the aircraft covers it,
# seconds at 300-800 m (the seed-3 approach: 7.5 s at one pixel under the fuselage, while the
# cloud behind it darkened by 6 grey levels); when the wing moves off it, the stale level
# differs from the sky in the aircraft's own sign by more than the 3 grey levels, so it is
# kept again, and again, while it stays inside the region (3 px past the tip), and the tip
# stage reads it as wing: left tip 2-8 px long for 10-20 frames at a time (seed 3, H.264
# 8 Mbit/s: span sd 0.95 / 1.17 px at 300-500 / 500-800 m against 0.26-0.39 / 0.39-0.60 on
# seeds 1, 2, 4). The aircraft itself differs by 25-50 grey levels at its wing tips there
# (the region's 90th percentile 80-145), so 0.1 of it (8-15) keeps the aircraft and lets
# such a residue heal. Measured (docs/core.md, session 12): 0.05 left most of it, 0.15
# took the mp4v seed-4 2-sigma range coverage to 0.89.
KEEP_K_SIGMA = 3.0
KEEP_MIN_DN = 3.0
KEEP_FRACTION = 0.1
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
    KEEP_K_SIGMA noise (at least KEEP_MIN_DN grey levels) and by more than KEEP_FRACTION of
    the aircraft's own contrast (the 90th percentile of the region's pixels above that
    threshold), grown by KEEP_SKIRT_PX. The rest
    follows the frame like the sky around it, so what a fill leaves (cloud texture) does not
    build up next to the wing tips, and a ghost of the aircraft (the opposite sign) heals.
    new is not modified; its gradient is re-taken around the box.
    """
    x0, y0, x1, y1 = box
    old_box = old.mean[y0:y1, x0:x1]
    d = gray[y0:y1, x0:x1].astype(np.float32) - old_box
    sign = 1.0 if float(d[region].sum()) >= 0 else -1.0
    thr = max(KEEP_K_SIGMA * old.noise_sigma, KEEP_MIN_DN)
    signed = sign * d
    above = signed[region & (signed > thr)]
    if KEEP_FRACTION > 0 and above.size:
        # The aircraft's own contrast: a stale background level a few grey levels off in the
        # aircraft's sign (cloud that drifted behind it) is not the aircraft (KEEP_FRACTION).
        thr = max(thr, KEEP_FRACTION * float(np.percentile(above, 90)))
    k = 2 * KEEP_SKIRT_PX + 1
    body = cv2.dilate((signed > thr).astype(np.uint8), np.ones((k, k), np.uint8)) > 0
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
