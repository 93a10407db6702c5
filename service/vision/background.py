"""Adaptive sky background (paper B section 2.1, step 1: frame minus background frame).

The background is a float32 running average of the grey sky. It must follow drifting clouds
and slow illumination change but must not absorb the aircraft, which on a straight-in
approach hardly moves in the image. Two measures keep the aircraft out of it:

- selective update: pixels inside the tracked target's box (grown by a margin) keep their
  old background value;
- spatial initialisation: in plain sky, small compact objects of the first frame are replaced
  by a large median of it, so an aircraft already in view at start is still found by
  differencing (a plain first-frame background would contain it); textured ground keeps the
  first frame's values.
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass, replace

import cv2
import numpy as np
import numpy.typing as npt

from service.vision import kernels
from service.vision.median_kernels import median_f32

F32Array = npt.NDArray[np.float32]
U8Array = npt.NDArray[np.uint8]

BoxXYXY = tuple[int, int, int, int]

# Neighbourhood (pixels) and outlier density below which a region counts as plain sky.
TEXTURE_WINDOW_PX = 64
PLAIN_SKY_DENSITY = 0.03
# Smallest residual (grey levels) that marks an object to erase from the first background.
INIT_MIN_RESIDUAL = 6.0
# Box size smoothing the border of a Coons-filled patch, pixels.
CURVE_SMOOTH_PX = 9
# sigma = MAD / 0.6745 for Gaussian noise.
MAD_TO_SIGMA = 1.4826
_DILATE_3X3 = np.ones((3, 3), np.uint8)
# Pixels around a window within which its edge map equals the whole frame's: one for the 3x3
# Sobel, one for the 3x3 maximum (edge_in).
EDGE_MARGIN_PX = 2


def _simd_sort() -> bool:
    """Whether numpy sorts float32 with its x86 SIMD kernels (AVX2 or AVX-512)."""
    try:
        umath = importlib.import_module("numpy._core._multiarray_umath")
    except ImportError:  # another numpy layout: take its sort to be the plain one
        return False
    features = getattr(umath, "__cpu_features__", {})
    return bool(features.get("AVX2") or features.get("AVX512_SKX"))


# robust_noise_sigma's medians come from numpy's sort when it is vectorised.
SIMD_SORT = _simd_sort()


@dataclass(frozen=True, slots=True)
class BackgroundModel:
    """mean: (H, W) float32 grey background. Never written in place: updates return new models.

    noise_sigma: robust 1-sigma of (frame - background) in grey levels, smoothed over frames.
    frames_since_update: frames since the last full-frame update (updates are periodic).
    edge: (H, W) float32 gradient magnitude of mean (grey levels per pixel): a camera shake
    of d pixels changes a pixel by about d * edge, which the threshold must allow for; None
    when not computed yet (update_background leaves it to edge_in / with_edge, so a tracked
    frame takes it only inside its gated window). local_edge: the same map inside
    local_edge_box only (with_local_edge: the frames between two refreshes of a track reuse
    it), None when not computed.
    """

    mean: F32Array
    noise_sigma: float
    frames_since_update: int = 0
    edge: F32Array | None = None
    local_edge: F32Array | None = None
    local_edge_box: BoxXYXY | None = None

    @property
    def size_wh(self) -> tuple[int, int]:
        return int(self.mean.shape[1]), int(self.mean.shape[0])


def to_gray(image: U8Array) -> U8Array:
    """(H, W) uint8 grey or (H, W, 3) uint8 BGR -> (H, W) uint8 grey (a view if already grey)."""
    if image.ndim == 2:
        return image
    return np.asarray(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), dtype=np.uint8)


def init_background(gray: U8Array, median_px: int, k_sigma: float = 4.0) -> BackgroundModel:
    """First background from one frame, with small compact objects in plain sky erased.

    med: the frame's median over a median_px window (computed at half resolution). Pixels
    that differ from med by more than k_sigma noise, in a neighbourhood where such pixels are
    rare (plain sky, not grass or trees), take the median value; everything else keeps the
    frame's own value, so textured ground does not light up in the first differences.
    """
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


def median_by_sort(values: npt.NDArray[np.floating]) -> float:
    """The value of np.median(values) (all elements), from a full sort.

    numpy's sort is vectorised (SIMD) and its partition is not: on the 57 600 float32 samples
    of robust_noise_sigma a sort takes ~30 us, np.median's partition ~240 us. The middle
    order statistics are the same values either way, and their mean is taken as np.median
    takes it (in the array's own precision; a NaN anywhere gives NaN, an empty array NaN).
    Only a zero median may come out with the other sign than np.median's (which sign numpy
    gives depends on how its partition happens to order +0 and -0); callers here subtract
    it and take the absolute value or a sum, where the sign of a zero does not show.
    """
    flat = np.sort(values, axis=None)
    n = int(flat.size)
    if n == 0 or np.isnan(flat[-1]):
        return math.nan
    k = n // 2
    if n % 2:
        return float(flat[k])
    # np.median: mean of the two middle values, their sum rounded to the array's dtype.
    return float(flat[k - 1 : k + 1].sum() / 2)


def robust_noise_sigma(diff: F32Array, step: int = 4) -> float:
    """1-sigma noise of a difference image: median absolute deviation, then clipped RMS.

    Sub-sampled by `step` in both axes for speed; the aircraft covers a tiny fraction of the
    frame, so the estimate ignores it. Compressed video often has most differences exactly 0
    (MAD = 0), so the MAD only seeds a 3-sigma-clipped RMS, which sees the real spread.
    """
    sample = diff[::step, ::step]
    if sample.size < 16:
        sample = diff
    # np.median's values either way: numpy's SIMD sort (x86-64 with AVX2) is the faster here
    # (the estimate of a 720p frame 0.27 against 0.67 ms with the radix select, AMD EPYC),
    # the kernels' linear-time select where numpy sorts without SIMD (~25 ns a sample).
    radix = not SIMD_SORT and kernels.enabled() and sample.dtype == np.float32
    median = median_f32 if radix else median_by_sort
    med = median(sample)
    dev = np.abs(sample - med)
    sigma = max(float(MAD_TO_SIGMA * median(dev)), 0.25)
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
    (fill="freeze"). Returns a new model; bg is not modified.
    """
    # One pass, the uint8 frame converted on the fly (bit-identical to converting it first).
    new: F32Array = np.asarray(
        cv2.addWeighted(bg.mean, 1.0 - alpha, gray, alpha, 0.0, dtype=cv2.CV_32F),
        dtype=np.float32,
    )
    h, w = new.shape
    for box in keep_boxes:
        x0, y0, x1, y1 = max(box[0], 0), max(box[1], 0), min(box[2], w), min(box[3], h)
        if fill == "freeze":
            new[y0:y1, x0:x1] = bg.mean[y0:y1, x0:x1]
        elif x1 - x0 >= 3 and y1 - y0 >= 3:
            new[y0:y1, x0:x1] = coons_fill(new[y0:y1, x0:x1])
    # The edge map is left to edge_in / with_edge: a gated frame needs it only in its window.
    return BackgroundModel(new, bg.noise_sigma, 0, None)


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


def hypot32(gx: F32Array, gy: F32Array, *, in_place: bool = False) -> F32Array:
    """sqrt(gx^2 + gy^2) in IEEE float32, bit-identical whatever the arrays' memory alignment.

    Not cv2.magnitude: its vectorised and scalar paths differ in the last bit, and which one a
    pixel takes depends on the alignment, so the same frames gave different masks (and track
    CSVs) from run to run. in_place: gx and gy are overwritten (fewer full-frame passes).
    """
    if not in_place:
        return np.sqrt(gx * gx + gy * gy)
    np.multiply(gx, gx, out=gx)
    np.multiply(gy, gy, out=gy)
    np.add(gx, gy, out=gx)
    return np.sqrt(gx, out=gx)


def gradient_magnitude(mean: F32Array) -> F32Array:
    """(H, W) float32 |grad| of the background (grey levels per pixel, max over 3x3)."""
    if kernels.enabled():
        return kernels.gradient_magnitude(mean)  # the same in one compiled pass
    gx = np.asarray(cv2.Sobel(mean, cv2.CV_32F, 1, 0, ksize=3, scale=0.125), np.float32)
    gy = np.asarray(cv2.Sobel(mean, cv2.CV_32F, 0, 1, ksize=3, scale=0.125), np.float32)
    mag = hypot32(gx, gy, in_place=True)
    return np.asarray(cv2.dilate(mag, _DILATE_3X3, dst=gy), dtype=np.float32)


def edge_in(bg: BackgroundModel, box: BoxXYXY) -> F32Array:
    """(y1 - y0, x1 - x0) float32 gradient magnitude of the background inside box.

    The stored map's crop when there is one (the whole frame's, or the local one when box
    lies inside it); else gradient_magnitude of the mean around the
    box (EDGE_MARGIN_PX more on each side, within the frame), cropped: the same values as
    the whole frame's map (both filters are 3x3 and reflect at the frame's own border only).
    """
    x0, y0, x1, y1 = box
    if bg.edge is not None:
        return bg.edge[y0:y1, x0:x1]
    if bg.local_edge is not None and bg.local_edge_box is not None:
        e0, f0, e1, f1 = bg.local_edge_box
        if e0 <= x0 and f0 <= y0 and x1 <= e1 and y1 <= f1:
            return bg.local_edge[y0 - f0 : y1 - f0, x0 - e0 : x1 - e0]
    w, h = bg.size_wh
    m = EDGE_MARGIN_PX
    a0, b0, a1, b1 = max(0, x0 - m), max(0, y0 - m), min(w, x1 + m), min(h, y1 + m)
    local = gradient_magnitude(bg.mean[b0:b1, a0:a1])
    return local[y0 - b0 : y1 - b0, x0 - a0 : x1 - a0]


def with_edge(bg: BackgroundModel) -> BackgroundModel:
    """bg with its whole-frame edge map (computed once per background, for whole-frame
    searches; bg itself if it has one)."""
    return bg if bg.edge is not None else replace(bg, edge=gradient_magnitude(bg.mean))


def with_local_edge(bg: BackgroundModel, box: BoxXYXY, margin_px: int) -> BackgroundModel:
    """bg holding the edge map (edge_in's values) over box: itself when its whole-frame or
    local map already covers box, else with a local map over box grown by margin_px (within
    the frame), so that the next frames' boxes, a few pixels away, still lie inside it."""
    x0, y0, x1, y1 = box
    if bg.edge is not None:
        return bg
    if bg.local_edge is not None and bg.local_edge_box is not None:
        e0, f0, e1, f1 = bg.local_edge_box
        if e0 <= x0 and f0 <= y0 and x1 <= e1 and y1 <= f1:
            return bg
    w, h = bg.size_wh
    grown = (max(0, x0 - margin_px), max(0, y0 - margin_px), min(w, x1 + margin_px),
             min(h, y1 + margin_px))  # fmt: skip
    local = edge_in(replace(bg, local_edge=None, local_edge_box=None), grown)
    return replace(bg, local_edge=local, local_edge_box=grown)


# The camera's gain (auto exposure, a cloud over the sun on fixed exposure) steps the whole
# image at once. Sampled every GAIN_GRID_PX pixels (3600 samples at 720p) where neither the
# background nor the frame is near black or clipped: their median ratio is the step.
GAIN_GRID_PX = 16
GAIN_MIN_DN = 16.0
GAIN_MAX_DN = 250.0
# Ratios outside this are not a gain step (a black or a garbage frame): left alone.
GAIN_RATIO_RANGE = (0.5, 2.0)


def gain_ratio(image: npt.NDArray[np.uint8], bg: BackgroundModel) -> float:
    """median(frame / background) over a sparse grid (GAIN_GRID_PX) of the pixels in
    [GAIN_MIN_DN, GAIN_MAX_DN] in both: how much brighter the frame is than the background
    (1.0 when the camera's gain has not changed); NaN with fewer than 100 such pixels.
    image: (H, W) grey or (H, W, 3) BGR, the background's size."""
    g = GAIN_GRID_PX // 2
    sample = np.ascontiguousarray(image[g::GAIN_GRID_PX, g::GAIN_GRID_PX])
    gray = to_gray(sample).astype(np.float32)
    ref = bg.mean[g::GAIN_GRID_PX, g::GAIN_GRID_PX]
    ok = (gray >= GAIN_MIN_DN) & (gray <= GAIN_MAX_DN) & (ref >= GAIN_MIN_DN) & (ref <= GAIN_MAX_DN)
    if int(ok.sum()) < 100:
        return math.nan
    return float(np.median(gray[ok] / ref[ok]))


def with_gain(bg: BackgroundModel, ratio: float) -> BackgroundModel:
    """bg as the camera would see it after its gain changed by ratio: the mean times ratio,
    clipped at 255 as the camera's bright sky is; the edge maps are dropped (edge_in and
    with_edge take them again from the new mean where they are read: a step is rare). A
    new model; bg is not modified."""
    mean = np.minimum(bg.mean * np.float32(ratio), np.float32(255.0))
    return replace(bg, mean=np.asarray(mean, dtype=np.float32), edge=None, local_edge=None,
                   local_edge_box=None)  # fmt: skip


def with_noise(bg: BackgroundModel, measured_sigma: float, weight: float) -> BackgroundModel:
    """Blend a new noise measurement into the model (exponential smoothing with weight)."""
    sigma = (1.0 - weight) * bg.noise_sigma + weight * measured_sigma
    return BackgroundModel(bg.mean, float(sigma), bg.frames_since_update + 1, bg.edge)
