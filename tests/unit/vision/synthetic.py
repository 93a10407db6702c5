"""Synthetic aircraft images for the core's unit tests: an anti-aliased front silhouette.

The silhouette is sampled on a 16 x 16 grid of sample centres per pixel, so each pixel
holds the coverage fraction to 1/256 (what a real sensor integrates).
Front view: a straight wing of `wing_thick_m` between the two tips, a round fuselage and a
vertical fin above it.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from calibration.camera_file import CameraIntrinsics
from service.geometry.wingspan_range import project_wing_tips

SUPERSAMPLE = 16


def coverage_image(
    cam: CameraIntrinsics,
    pos_cam_m: npt.NDArray[np.float64],
    wingspan_m: float,
    *,
    bank_rad: float = 0.0,
    wing_thick_m: float = 0.25,
    fuselage_m: float = 1.1,
) -> npt.NDArray[np.float32]:
    """(H, W) float32 coverage 0..1 of the aircraft silhouette at pos_cam_m."""
    w, h = cam.image_size_wh
    tips = project_wing_tips(cam, pos_cam_m, wingspan_m, bank_rad)  # (2, 2)
    f_px = cam.fx
    range_m = float(np.linalg.norm(pos_cam_m))
    px_per_m = f_px / range_m
    pad = math.ceil(2.0 * fuselage_m * px_per_m) + 4
    x0 = max(0, math.floor(tips[:, 0].min()) - pad)
    x1 = min(w, math.ceil(tips[:, 0].max()) + pad)
    y0 = max(0, math.floor(tips[:, 1].min()) - pad)
    y1 = min(h, math.ceil(tips[:, 1].max()) + pad)
    s = SUPERSAMPLE
    # Sample centres of an s x s grid inside every pixel; a sample counts when its centre is
    # inside a shape, so the mean is an unbiased coverage (no edge growth as with fillPoly).
    offs = (np.arange(s) + 0.5) / s - 0.5
    us = (np.arange(x0, x1)[:, None] + offs[None, :]).reshape(-1)
    vs = (np.arange(y0, y1)[:, None] + offs[None, :]).reshape(-1)
    uu, vv = np.meshgrid(us, vs)  # (h*s, w*s)
    a, b = tips[0], tips[1]
    length = float(np.linalg.norm(b - a))
    e = (b - a) / length
    n = np.array([-e[1], e[0]])
    c = 0.5 * (a + b)
    ds = (uu - c[0]) * e[0] + (vv - c[1]) * e[1]
    dt = (uu - c[0]) * n[0] + (vv - c[1]) * n[1]
    half_t = 0.5 * wing_thick_m * px_per_m
    r = 0.5 * fuselage_m * px_per_m
    inside = (np.abs(ds) <= 0.5 * length) & (np.abs(dt) <= half_t)
    inside |= ds**2 + dt**2 <= r**2
    inside |= (np.abs(ds) <= 0.12 * r) & (dt <= 0.0) & (dt >= -2.2 * r)
    small = inside.reshape(y1 - y0, s, x1 - x0, s).mean(axis=(1, 3)).astype(np.float32)
    out = np.zeros((h, w), np.float32)
    out[y0:y1, x0:x1] = small
    return out


def sky_with_aircraft(
    cam: CameraIntrinsics,
    pos_cam_m: npt.NDArray[np.float64] | None,
    wingspan_m: float,
    *,
    sky: float = 170.0,
    aircraft: float = 90.0,
    noise_sigma: float = 1.5,
    rng: np.random.Generator,
    bank_rad: float = 0.0,
    gradient: float = 0.02,
) -> npt.NDArray[np.uint8]:
    """(H, W) uint8 grey frame: a sky with a vertical gradient, the aircraft, Gaussian noise."""
    w, h = cam.image_size_wh
    base = sky + gradient * (np.arange(h, dtype=np.float32)[:, None] - h / 2.0)
    img = np.broadcast_to(base, (h, w)).astype(np.float32)
    if pos_cam_m is not None:
        cov = coverage_image(cam, pos_cam_m, wingspan_m, bank_rad=bank_rad)
        img = img * (1.0 - cov) + aircraft * cov
    img = img + np.asarray(rng.normal(0.0, noise_sigma, img.shape), dtype=np.float32)
    out: npt.NDArray[np.uint8] = np.clip(np.round(img), 0, 255).astype(np.uint8)
    return out
