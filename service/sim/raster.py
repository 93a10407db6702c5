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
    if len(tris_xy) == 0:
        return col, cov
    # per-triangle set-up, vectorised: sample bounding boxes and edge-function coefficients
    lo = np.ceil(tris_xy.min(axis=1)).astype(np.int64)  # (T, 2)
    hi = np.floor(tris_xy.max(axis=1)).astype(np.int64)
    lo = np.maximum(lo, 0)
    hi = np.minimum(hi, [w - 1, h - 1])
    a_, b_, c_ = tris_xy[:, 0], tris_xy[:, 1], tris_xy[:, 2]
    area = (b_[:, 0] - a_[:, 0]) * (c_[:, 1] - a_[:, 1]) - (b_[:, 1] - a_[:, 1]) * (
        c_[:, 0] - a_[:, 0]
    )
    keep = np.all(hi >= lo, axis=1) & (np.abs(area) > 1e-12)
    # w_i(x, y) = A_i x + B_i y + C_i: barycentric weight of vertex i
    coef = np.empty((len(tris_xy), 2, 3))
    for i, (p, q) in enumerate(((b_, c_), (c_, a_))):
        with np.errstate(divide="ignore", invalid="ignore"):
            coef[:, i, 0] = -(q[:, 1] - p[:, 1]) / area
            coef[:, i, 1] = (q[:, 0] - p[:, 0]) / area
            coef[:, i, 2] = (p[:, 0] * q[:, 1] - p[:, 1] * q[:, 0]) / area
    opaque = alphas >= 1.0
    order = np.concatenate([np.flatnonzero(opaque & keep), np.flatnonzero(~opaque & keep)])
    for t in order:
        x0, y0 = int(lo[t, 0]), int(lo[t, 1])
        x1, y1 = int(hi[t, 0]), int(hi[t, 1])
        xs = np.arange(x0, x1 + 1, dtype=np.float32)[None, :]
        ys = np.arange(y0, y1 + 1, dtype=np.float32)[:, None]
        k0, k1 = coef[t, 0].astype(np.float32), coef[t, 1].astype(np.float32)
        w0 = k0[0] * xs + (k0[1] * ys + k0[2])
        w1 = k1[0] * xs + (k1[1] * ys + k1[2])
        w2 = 1.0 - w0 - w1
        inside = (w0 >= 0) & (w1 >= 0) & (w2 >= 0)
        iz = tris_invz[t].astype(np.float32)
        invz = iz[2] + w0 * (iz[0] - iz[2]) + w1 * (iz[1] - iz[2])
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
