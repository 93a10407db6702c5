"""A small exact-coverage triangle rasterizer (z-buffered, premultiplied colour).

Why not cv2.fillPoly: it fills every pixel an edge touches, so a polygon grows by about one
pixel per edge; at supersampling factor 8 that biases a 10 px wingspan by 0.25 px (2.5 % of
range). Here a sample is inside a triangle when its centre is inside (edge functions >= 0), so
coverage counted over an S x S grid is an unbiased estimate of the exact area fraction.
Depth test on 1/z interpolated linearly in screen space (exact under perspective).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
F32Array = npt.NDArray[np.float32]


def rasterize(
    tris_xy: FloatArray,
    tris_invz: FloatArray,
    colours: FloatArray,
    alphas: FloatArray,
    shape_hw: tuple[int, int],
) -> tuple[F32Array, F32Array]:
    """Rasterize triangles on a sample grid whose sample (i, j) sits at x = j, y = i.

    tris_xy: (T, 3, 2) vertex coordinates in sample units. tris_invz: (T, 3) 1/depth.
    colours: (T, 3) BGR radiance. alphas: (T,) opacity (1 opaque; < 1 blended after all
    opaque triangles, e.g. a propeller disc).
    Returns premultiplied colour (H, W, 3) float32 and coverage (H, W) float32 in 0..1.
    """
    h, w = shape_hw
    col = np.zeros((h, w, 3), np.float32)
    cov = np.zeros((h, w), np.float32)
    zbuf = np.zeros((h, w), np.float32)
    opaque = alphas >= 1.0
    order = np.concatenate([np.flatnonzero(opaque), np.flatnonzero(~opaque)])
    for t in order:
        tri = tris_xy[t]
        x0 = max(int(np.ceil(tri[:, 0].min())), 0)
        x1 = min(int(np.floor(tri[:, 0].max())), w - 1)
        y0 = max(int(np.ceil(tri[:, 1].min())), 0)
        y1 = min(int(np.floor(tri[:, 1].max())), h - 1)
        if x1 < x0 or y1 < y0:
            continue
        (ax, ay), (bx, by), (cx, cy) = tri
        area = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
        if abs(area) < 1e-12:
            continue
        xs = np.arange(x0, x1 + 1, dtype=np.float64)[None, :]
        ys = np.arange(y0, y1 + 1, dtype=np.float64)[:, None]
        # barycentric weights (edge functions divided by twice the signed area)
        w0 = ((bx - xs) * (cy - ys) - (by - ys) * (cx - xs)) / area
        w1 = ((cx - xs) * (ay - ys) - (cy - ys) * (ax - xs)) / area
        w2 = 1.0 - w0 - w1
        inside = (w0 >= 0) & (w1 >= 0) & (w2 >= 0)
        if not inside.any():
            continue
        iz = tris_invz[t]
        invz = (w0 * iz[0] + w1 * iz[1] + w2 * iz[2]).astype(np.float32)
        zsub = zbuf[y0 : y1 + 1, x0 : x1 + 1]
        front = inside & (invz > zsub)
        if not front.any():
            continue
        csub = col[y0 : y1 + 1, x0 : x1 + 1]
        asub = cov[y0 : y1 + 1, x0 : x1 + 1]
        a = float(alphas[t])
        c = colours[t].astype(np.float32)
        if a >= 1.0:
            zsub[front] = invz[front]
            csub[front] = c
            asub[front] = 1.0
        else:
            csub[front] = a * c + (1.0 - a) * csub[front]
            asub[front] = a + (1.0 - a) * asub[front]
    return col, cov


def box_downsample(img: F32Array, factor: int) -> F32Array:
    """Average factor x factor blocks: (H*f, W*f[, C]) -> (H, W[, C])."""
    h, w = img.shape[0] // factor, img.shape[1] // factor
    if img.ndim == 3:
        r = img.reshape(h, factor, w, factor, img.shape[2]).mean(axis=(1, 3))
    else:
        r = img.reshape(h, factor, w, factor).mean(axis=(1, 3))
    return np.asarray(r, dtype=np.float32)
