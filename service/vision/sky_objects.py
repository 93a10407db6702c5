"""The first background with the objects that stand alone in the sky erased (paper B
section 2.1, step 1; issue 2's cold start at close range).

init_background (service.vision.background) erases small compact objects in plain sky with a
median: an aircraft larger than the median window, or in front of a cloud, stays in it, and
at close range it hardly moves, so the differences never show it. init_background_objects
finds objects by their sharp edges at any size and inpaints them from the sky around them.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import numpy.typing as npt

from service.vision.background import (
    BackgroundModel,
    F32Array,
    U8Array,
    gradient_magnitude,
    hypot32,
    robust_noise_sigma,
)

# Smallest sharpness (fine texture or gradient, grey levels) of an object's edge pixel.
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
INIT_RING_DENSITY = 0.02
INIT_RING_RESIDUAL = 3.0
INIT_RING_K_SIGMA = 3.0
# Gap (half-size pixels) joined between the ground's texture pixels when its top is sought.
INIT_GROUND_JOIN_PX = 5
# Closing of an object's edge pixels, their growth before they are inpainted (the blur
# skirt) and Telea's radius, pixels.
INIT_CLOSE_PX = 5
INIT_INPAINT_GROW_PX = 2
INIT_INPAINT_RADIUS_PX = 3


def init_background_objects(gray: U8Array, k_sigma: float = 4.0) -> BackgroundModel:
    """First background from one frame, with the objects that stand alone in the sky erased.

    An aircraft already in view at start (at close range it hardly moves, and it may be
    larger than any median window) must not be part of the first background, or the first
    differences show nothing of it; and a fill that leaves the cloud behind it wrong puts
    residuals next to its wing tips. Objects are found by their sharp edges: fine texture
    |frame - 5x5 median| or gradient magnitude (grey levels per pixel) above k_sigma noise
    and INIT_MIN_RESIDUAL, which soft clouds have little of and grass and trees have
    everywhere. These pixels, joined over INIT_JOIN_PX (half size), form components. One is
    an object in the sky when it keeps INIT_RING_PX (half size) from every image border (the
    ground touches one, and a ring around the object must fit in the frame), is at most half
    the frame wide and a third of it tall, the ring around it holds little texture
    (_stands_alone: open sky, not the tree line, grass or a textured cloud), it lies above
    the horizon (_ground_top; a runway marking is plain-bordered too), and one of its edges
    is sharper than INIT_OBJECT_PEAK_DN (and INIT_OBJECT_PEAK_K_SIGMA noise) in the fine
    texture (a crisp bit of cloud has a steep gradient there too, but not a fine peak). Its
    own edge pixels, closed and with their holes filled, are inpainted from the sky around
    them (_inpaint_object); every other pixel keeps the frame's value. gray: (H, W) uint8.
    """
    h, w = gray.shape
    frame = gray.astype(np.float32)
    fine = frame - cv2.medianBlur(gray, 5).astype(np.float32)
    sigma = robust_noise_sigma(fine)
    # Straight edges survive the 5x5 median (a thick wing at close range shows none there):
    # the gradient finds them.
    gx = np.asarray(cv2.Sobel(frame, cv2.CV_32F, 1, 0, ksize=3, scale=0.125), np.float32)
    gy = np.asarray(cv2.Sobel(frame, cv2.CV_32F, 0, 1, ksize=3, scale=0.125), np.float32)
    grad = hypot32(gx, gy)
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
