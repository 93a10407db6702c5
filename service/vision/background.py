"""Adaptive sky background (paper B section 2.1, step 1: frame minus background frame).

The background is a float32 running average of the grey sky. It must follow drifting clouds
and slow illumination change but must not absorb the aircraft, which on a straight-in
approach hardly moves in the image. Two measures keep the aircraft out of it:

- selective update: pixels inside the tracked target's box (grown by a margin) keep their
  old background value;
- spatial initialisation: in plain sky, small compact objects of the first frame are replaced
  by a large median of it, so an aircraft already in view at start is still found by
  differencing (a plain first-frame background would contain it); textured ground keeps the
  first frame's values. init_background_objects (opt-in) also erases an aircraft that is
  larger than the median window or stands in front of a cloud.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

F32Array = npt.NDArray[np.float32]
U8Array = npt.NDArray[np.uint8]
FloatArray = npt.NDArray[np.float64]

BoxXYXY = tuple[int, int, int, int]

# Neighbourhood (pixels) and outlier density below which a region counts as plain sky.
TEXTURE_WINDOW_PX = 64
PLAIN_SKY_DENSITY = 0.03
# Smallest residual (grey levels) that marks an object to erase from the first background
# (and, in init_background_objects, the smallest fine-texture residual of an object's edge).
INIT_MIN_RESIDUAL = 6.0
# An object to erase has an edge sharper than this (fine texture, grey levels and noise
# sigmas): measured on rendered frames, an aircraft at 600-2400 m shows 35-47, the crisp bits
# of cloud that pass the other tests 7-12.
INIT_OBJECT_PEAK_DN = 16.0
INIT_OBJECT_PEAK_K_SIGMA = 8.0
# Gap (half-size pixels) joined between the edge pixels of one object.
INIT_JOIN_PX = 3
# An object stands alone when the ring around its box (half-size pixels wide, at least) holds
# at most this density of texture pixels (fine texture above INIT_RING_RESIDUAL grey levels
# and INIT_RING_K_SIGMA noise; measured on rendered frames: open sky 0-0.01, soft cloud
# 0.02-0.05, tree tops ~0.07, grass ~0.1).
INIT_RING_PX = 8
# Gap (half-size pixels) joined between the ground's texture pixels when its top is sought.
INIT_GROUND_JOIN_PX = 5
INIT_RING_DENSITY = 0.02
INIT_RING_RESIDUAL = 3.0
INIT_RING_K_SIGMA = 3.0
# Closing of an object's edge pixels, their growth before they are inpainted (the blur
# skirt) and Telea's radius, pixels.
INIT_CLOSE_PX = 5
INIT_INPAINT_GROW_PX = 2
INIT_INPAINT_RADIUS_PX = 3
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
# Box size smoothing the border of a Coons-filled patch, pixels.
CURVE_SMOOTH_PX = 9
# sigma = MAD / 0.6745 for Gaussian noise.
MAD_TO_SIGMA = 1.4826


@dataclass(frozen=True, slots=True)
class BackgroundModel:
    """mean: (H, W) float32 grey background. Never written in place: updates return new models.

    noise_sigma: robust 1-sigma of (frame - background) in grey levels, smoothed over frames.
    frames_since_update: frames since the last full-frame update (updates are periodic).
    edge: (H, W) float32 gradient magnitude of mean (grey levels per pixel): a camera shake
    of d pixels changes a pixel by about d * edge, which the threshold must allow for.
    """

    mean: F32Array
    noise_sigma: float
    frames_since_update: int = 0
    edge: F32Array | None = None

    @property
    def size_wh(self) -> tuple[int, int]:
        return int(self.mean.shape[1]), int(self.mean.shape[0])


def to_gray(image: U8Array) -> U8Array:
    """(H, W) uint8 grey or (H, W, 3) uint8 BGR -> (H, W) uint8 grey (a view if already grey)."""
    if image.ndim == 2:
        return image
    return np.asarray(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), dtype=np.uint8)


def init_background(
    gray: U8Array, median_px: int, k_sigma: float = 4.0, *, objects: bool = False
) -> BackgroundModel:
    """First background from one frame, with small compact objects in plain sky erased.

    med: the frame's median over a median_px window (computed at half resolution). Pixels
    that differ from med by more than k_sigma noise, in a neighbourhood where such pixels are
    rare (plain sky, not grass or trees), take the median value; everything else keeps the
    frame's own value, so textured ground does not light up in the first differences.
    objects=True: init_background_objects instead (erases objects of any size, also in
    front of clouds).
    """
    if objects:
        return init_background_objects(gray, median_px, k_sigma)
    k = max(3, (median_px // 2) | 1)
    small = cv2.resize(gray, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA)
    med_small = cv2.medianBlur(small, k)
    med = np.asarray(
        cv2.resize(med_small, (gray.shape[1], gray.shape[0]), interpolation=cv2.INTER_LINEAR),
        dtype=np.float32,
    )
    frame = gray.astype(np.float32)
    resid = frame - med
    sigma = robust_noise_sigma(resid)
    blob = (np.abs(resid) > max(k_sigma * sigma, INIT_MIN_RESIDUAL)).astype(np.float32)
    density = cv2.blur(
        cv2.resize(blob, None, fx=0.25, fy=0.25, interpolation=cv2.INTER_AREA),
        (TEXTURE_WINDOW_PX // 4, TEXTURE_WINDOW_PX // 4),
    )
    density = cv2.resize(density, (gray.shape[1], gray.shape[0]), interpolation=cv2.INTER_LINEAR)
    grown = cv2.dilate(blob, np.ones((9, 9), np.uint8))
    replace = (grown > 0) & (density < PLAIN_SKY_DENSITY)
    mean = np.where(replace, med, frame).astype(np.float32)
    return BackgroundModel(mean, sigma, 0, gradient_magnitude(mean))


def init_background_objects(
    gray: U8Array, median_px: int = 0, k_sigma: float = 4.0
) -> BackgroundModel:
    """First background from one frame, with the objects that stand alone in the sky erased.

    An aircraft already in view at start (at close range it hardly moves, and it may be
    larger than any median window) must not be part of the first background, or the first
    differences show nothing of it; and a fill that leaves the cloud behind it wrong puts
    residuals next to its wing tips. Objects are found by their sharp edges: fine texture
    |frame - 5x5 median| or gradient magnitude (grey levels per pixel) above k_sigma noise
    and INIT_MIN_RESIDUAL, which soft clouds have little of and grass and trees have
    everywhere. The
    fine-texture pixels, joined over INIT_JOIN_PX (half size), form components. One is an
    object in the sky when it keeps INIT_RING_PX (half size) from every image border (the
    ground touches one, and a ring around the object must fit in the frame), is at most half the
    frame wide and a third of it tall, the ring around it holds little texture
    (_stands_alone: open sky, not the tree line, grass or a textured cloud), it lies
    above the horizon (_ground_top; a runway marking is plain-bordered too), and one of its
    edges is sharper than INIT_OBJECT_PEAK_DN (and INIT_OBJECT_PEAK_K_SIGMA noise) in the fine
    texture (a crisp bit of cloud has a steep gradient there too, but not a fine peak). Its own
    edge pixels, closed and with their holes filled, are inpainted from the sky around them
    (_inpaint_object); every other pixel keeps the frame's value. median_px is not used (the
    signature is init_background's).
    """
    del median_px
    h, w = gray.shape
    frame = gray.astype(np.float32)
    fine = frame - cv2.medianBlur(gray, 5).astype(np.float32)
    sigma = robust_noise_sigma(fine)
    # Straight edges survive the 5x5 median (a thick wing at close range shows none there):
    # the gradient finds them.
    gx = cv2.Sobel(frame, cv2.CV_32F, 1, 0, ksize=3, scale=0.125)
    gy = cv2.Sobel(frame, cv2.CV_32F, 0, 1, ksize=3, scale=0.125)
    grad = np.asarray(cv2.magnitude(gx, gy), dtype=np.float32)
    sharp = np.maximum(np.abs(fine), grad)  # (H, W) grey levels (per pixel)
    texture = (sharp > max(k_sigma * sigma, INIT_MIN_RESIDUAL)).astype(np.uint8)
    # Half resolution: joining and labelling cost a quarter, and boxes need no finer grid.
    small = cv2.resize(texture, (w // 2, h // 2), interpolation=cv2.INTER_AREA)
    join = np.ones((INIT_JOIN_PX, INIT_JOIN_PX), np.uint8)
    small = cv2.dilate((small > 0).astype(np.uint8), join)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(small, connectivity=8)
    mean = frame.copy()
    # Summed-area table of the half-size fine texture at a lower threshold (grass and tree
    # tops, which the object threshold leaves sparse, come out dense): density around objects.
    weak = np.abs(fine) > max(INIT_RING_K_SIGMA * sigma, INIT_RING_RESIDUAL)
    raw = cv2.resize(weak.astype(np.uint8), (w // 2, h // 2), interpolation=cv2.INTER_NEAREST)
    sat = np.asarray(cv2.integral(raw), dtype=np.int32)
    ground_top = _ground_top(np.asarray(raw, dtype=np.uint8))
    peak = max(INIT_OBJECT_PEAK_K_SIGMA * sigma, INIT_OBJECT_PEAK_DN)
    for i in range(1, n):
        x, y, bw, bh = (int(stats[i, j]) for j in range(4))
        r = INIT_RING_PX
        if x < r or y < r or x + bw > w // 2 - r or y + bh > h // 2 - r:
            continue  # at the border: ground, or an object partly outside the frame
        if 2 * bw > 0.5 * w or 2 * bh > h / 3 or not _stands_alone(sat, (x, y, bw, bh)):
            continue
        lo, hi = max(0, x - INIT_RING_PX), min(w // 2, x + bw + INIT_RING_PX)
        if y + bh + INIT_RING_PX > int(ground_top[lo:hi].min()):
            continue  # on or below the horizon: a runway marking, a vehicle, a tree top
        x0, y0, x1, y1 = 2 * x, 2 * y, min(w, 2 * (x + bw)), min(h, 2 * (y + bh))
        comp = cv2.resize(
            (labels[y : y + bh, x : x + bw] == i).astype(np.uint8),
            (x1 - x0, y1 - y0),
            interpolation=cv2.INTER_NEAREST,
        )
        # The object's own edge pixels (not the joined halo around them).
        edges = (comp > 0) & (texture[y0:y1, x0:x1] > 0)
        if not np.any(np.abs(fine[y0:y1, x0:x1][edges]) > peak):
            continue  # a crisp bit of cloud: erasing it would only leave a residual
        _inpaint_object(mean, gray, edges, (x0, y0))
    # The background is one noisy frame: the next differences carry the noise of two frames.
    return BackgroundModel(mean, math.sqrt(2.0) * sigma, 0, gradient_magnitude(mean))


def _inpaint_object(
    mean: F32Array, gray: U8Array, edges: npt.NDArray[np.bool_], origin_xy: tuple[int, int]
) -> None:
    """Fill one object of the first frame from the sky around it, in place in mean.

    edges: (h, w) the object's fine-texture pixels, the box's top-left at origin_xy. They
    are closed over INIT_CLOSE_PX and their holes filled (a large fuselage has no fine
    texture inside), the mask is grown by INIT_INPAINT_GROW_PX for the blur skirt, and the
    masked pixels are inpainted (Telea) from the unmasked ones around: the cloud behind the
    object continues into it, where a fill of the whole box would leave the cloud's
    structure as a residual. The tighter the mask, the smaller what the fill gets wrong.
    """
    hh, ww = mean.shape
    g = INIT_INPAINT_GROW_PX
    pad = 2 + INIT_CLOSE_PX + g
    ox, oy = origin_xy
    eh, ew = edges.shape
    x0, y0 = max(0, ox - pad), max(0, oy - pad)
    x1, y1 = min(ww, ox + ew + pad), min(hh, oy + eh + pad)
    m = np.zeros((y1 - y0 + 2, x1 - x0 + 2), np.uint8)  # one spare pixel all round
    m[oy - y0 + 1 : oy - y0 + 1 + eh, ox - x0 + 1 : ox - x0 + 1 + ew] = edges
    k = np.ones((INIT_CLOSE_PX, INIT_CLOSE_PX), np.uint8)
    m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, k)
    outside = m.copy()
    cv2.floodFill(outside, None, (0, 0), 1)
    solid = ((m > 0) | (outside == 0)).astype(np.uint8)[1:-1, 1:-1]
    mask = cv2.dilate(solid, np.ones((2 * g + 1, 2 * g + 1), np.uint8))
    patch = cv2.inpaint(gray[y0:y1, x0:x1], mask, INIT_INPAINT_RADIUS_PX, cv2.INPAINT_TELEA)
    sel = mask > 0
    mean[y0:y1, x0:x1][sel] = patch[sel].astype(np.float32)


def _ground_top(texture_half: npt.NDArray[np.uint8]) -> npt.NDArray[np.int64]:
    """(w,) first row of the ground in each column of a half-size texture mask, h if none.

    The ground is what the texture components (joined over INIT_GROUND_JOIN_PX) that touch
    the left, right or bottom border cover; its top edge is the horizon (the tree line, the
    far edge of the grass). Textured clouds touching a side border count too, which only
    makes the test stricter there.
    """
    hh = texture_half.shape[0]
    k = np.ones((INIT_GROUND_JOIN_PX, INIT_GROUND_JOIN_PX), np.uint8)
    joined = cv2.dilate(texture_half, k)
    _, labels = cv2.connectedComponents(joined, connectivity=8)
    edge = np.concatenate([labels[-1, :], labels[:, 0], labels[:, -1]])
    ground = np.isin(labels, np.unique(edge[edge > 0]))
    top = np.where(ground.any(axis=0), ground.argmax(axis=0), hh)
    return np.asarray(top, dtype=np.int64)


def _stands_alone(sat: npt.NDArray[np.int32], xywh: tuple[int, int, int, int]) -> bool:
    """True when the ring around a box (half-size pixels; as wide as half the box's larger
    side, at least INIT_RING_PX) holds few texture pixels: the object stands in open sky,
    not on the tree line, the ground or inside a textured cloud edge."""
    x, y, bw, bh = xywh
    hh, ww = sat.shape[0] - 1, sat.shape[1] - 1
    r = max(INIT_RING_PX, max(bw, bh) // 2)
    x0, y0, x1, y1 = max(0, x - r), max(0, y - r), min(ww, x + bw + r), min(hh, y + bh + r)

    def box_sum(a0: int, b0: int, a1: int, b1: int) -> int:
        return int(sat[b1, a1] - sat[b0, a1] - sat[b1, a0] + sat[b0, a0])

    ring = box_sum(x0, y0, x1, y1) - box_sum(x, y, x + bw, y + bh)
    area = (x1 - x0) * (y1 - y0) - bw * bh
    return bool(area > 0 and ring <= INIT_RING_DENSITY * area)


def robust_noise_sigma(diff: F32Array, step: int = 4) -> float:
    """1-sigma noise of a difference image: median absolute deviation, then clipped RMS.

    Sub-sampled by `step` in both axes for speed; the aircraft covers a tiny fraction of the
    frame, so the estimate ignores it. Compressed video often has most differences exactly 0
    (MAD = 0), so the MAD only seeds a 3-sigma-clipped RMS, which sees the real spread.
    """
    sample = diff[::step, ::step]
    if sample.size < 16:
        sample = diff
    med = float(np.median(sample))
    dev = np.abs(sample - med)
    sigma = max(float(MAD_TO_SIGMA * np.median(dev)), 0.25)
    for _ in range(2):
        inl = dev[dev < 3.0 * sigma]
        if inl.size < 16:
            break
        # 1.0135: the variance lost by clipping a Gaussian at 3 sigma.
        sigma = max(1.0135 * float(np.sqrt(np.mean(inl * inl))), 0.25)
    return sigma


def update_background(
    bg: BackgroundModel,
    gray: U8Array,
    alpha: float,
    keep_boxes: tuple[BoxXYXY, ...] = (),
    fill: str = "coons",
) -> BackgroundModel:
    """Running average bg <- (1 - alpha) bg + alpha * gray, except inside keep_boxes.

    alpha: weight of the new frame (0..1). keep_boxes: (x0, y0, x1, y1) pixel boxes around
    the target: their inside is not averaged (that would absorb the aircraft) but filled by
    a Coons patch from the updated background on the box's border, so the sky behind the
    aircraft still follows drifting clouds (fill="coons"), or keeping the old background
    (fill="freeze"), or the old background plus the Coons patch of the border's change
    (fill="delta": keeps the sky's texture behind the aircraft). Returns a new model; bg is
    not modified.
    """
    new: F32Array = np.asarray(
        cv2.addWeighted(bg.mean, 1.0 - alpha, gray.astype(np.float32), alpha, 0.0),
        dtype=np.float32,
    )
    h, w = new.shape
    for box in keep_boxes:
        x0, y0, x1, y1 = max(box[0], 0), max(box[1], 0), min(box[2], w), min(box[3], h)
        if fill == "freeze":
            new[y0:y1, x0:x1] = bg.mean[y0:y1, x0:x1]
        elif fill == "delta" and x1 - x0 >= 3 and y1 - y0 >= 3:
            # The old inside plus the Coons patch of the change on the border: the sky's
            # texture behind the aircraft stays, its illumination follows the surroundings.
            old = bg.mean[y0:y1, x0:x1]
            new[y0:y1, x0:x1] = old + coons_fill(new[y0:y1, x0:x1] - old)
        elif x1 - x0 >= 3 and y1 - y0 >= 3:
            new[y0:y1, x0:x1] = coons_fill(new[y0:y1, x0:x1])
    return BackgroundModel(new, bg.noise_sigma, 0, gradient_magnitude(new))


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


def coons_fill(patch: F32Array) -> F32Array:
    """(h, w) patch -> the same border, inside the bilinearly blended (Coons) interpolation."""
    h, w = patch.shape
    u = np.linspace(0.0, 1.0, w, dtype=np.float32)[None, :]
    v = np.linspace(0.0, 1.0, h, dtype=np.float32)[:, None]
    # Smooth the border first: a noisy border pixel would otherwise paint a streak straight
    # across the patch, right through a wing line.
    k = max(1, min(CURVE_SMOOTH_PX, h, w))
    sm = np.asarray(cv2.blur(patch, (k, k), borderType=cv2.BORDER_REPLICATE), dtype=np.float32)
    top, bottom = sm[0:1, :], sm[h - 1 : h, :]
    left, right = sm[:, 0:1], sm[:, w - 1 : w]
    c00, c01 = sm[0, 0], sm[0, w - 1]
    c10, c11 = sm[h - 1, 0], sm[h - 1, w - 1]
    out = (
        (1 - v) * top
        + v * bottom
        + (1 - u) * left
        + u * right
        - ((1 - u) * (1 - v) * c00 + u * (1 - v) * c01 + (1 - u) * v * c10 + u * v * c11)
    )
    return np.asarray(out, dtype=np.float32)


def gradient_magnitude(mean: F32Array) -> F32Array:
    """(H, W) float32 |grad| of the background (grey levels per pixel, max over 3x3)."""
    gx = cv2.Sobel(mean, cv2.CV_32F, 1, 0, ksize=3, scale=0.125)
    gy = cv2.Sobel(mean, cv2.CV_32F, 0, 1, ksize=3, scale=0.125)
    mag = cv2.magnitude(gx, gy)
    return np.asarray(cv2.dilate(mag, np.ones((3, 3), np.uint8)), dtype=np.float32)


def with_noise(bg: BackgroundModel, measured_sigma: float, weight: float) -> BackgroundModel:
    """Blend a new noise measurement into the model (exponential smoothing with weight)."""
    sigma = (1.0 - weight) * bg.noise_sigma + weight * measured_sigma
    return BackgroundModel(bg.mean, float(sigma), bg.frames_since_update + 1, bg.edge)
