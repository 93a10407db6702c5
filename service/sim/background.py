"""The static scene behind the aircraft, computed once per run from every pixel's ray.

Each pixel's ray comes from the same camera model the tracker uses (undistortion through
service.geometry.pinhole), so the lens distortion of the horizon, tree line and runway is the
camera's own. Produces scene radiance in grey levels (before vignetting, drift and noise):
sky with a gradient from horizon to zenith, a tree line and buildings on the horizon, ground
with the runway, aerial haze with distance, and a periodic cloud texture that drifts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from calibration.camera_file import CameraIntrinsics
from calibration.station import Station
from service.geometry.pinhole import undistort_to_normalized
from service.sim.scenario import Scenario
from service.sim.site import camera_from_runway

F32Array = npt.NDArray[np.float32]
FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Background:
    """static_bgr: (H, W, 3) scene radiance. cloud_alpha: (H, Wt) periodic cloud opacity with
    Wt >= W (columns wrap). cloud_delta_bgr: (H, W, 3) cloud colour minus static, zero where
    there is no sky. vignette: (H, W) gain. haze_bgr: (3,) horizon haze colour."""

    static_bgr: F32Array
    cloud_alpha: F32Array
    cloud_delta_bgr: F32Array
    vignette: F32Array
    haze_bgr: FloatArray


def pixel_rays_cam(cam: CameraIntrinsics) -> FloatArray:
    """(H, W, 3) unit rays (camera frame) through every pixel centre."""
    w, h = cam.image_size_wh
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    xy = undistort_to_normalized(cam, np.column_stack([u.ravel(), v.ravel()]))
    rays = np.column_stack([xy, np.ones(len(xy))])
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    return rays.reshape(h, w, 3)


def _periodic_noise(rng: np.random.Generator, shape: tuple[int, int], beta: float) -> FloatArray:
    """Fractal noise with a 1/f^beta amplitude spectrum, periodic in both axes, std 1."""
    white = rng.standard_normal(shape)
    fy = np.fft.fftfreq(shape[0])[:, None]
    fx = np.fft.rfftfreq(shape[1])[None, :]
    f = np.sqrt((fx * 2.0) ** 2 + fy**2)  # features twice as wide as tall
    f[0, 0] = 1.0
    spec = np.fft.rfft2(white) / f**beta
    spec[0, 0] = 0.0
    n = np.fft.irfft2(spec, s=shape)
    return np.asarray(n / n.std(), dtype=np.float64)


def build_background(sc: Scenario, cam: CameraIntrinsics, station: Station) -> Background:
    rng = np.random.default_rng([sc.seed, 101])
    lt = sc.lighting
    w, h = cam.image_size_wh
    rays = pixel_rays_cam(cam)
    r_enu_cam = station.camera_pose.r_enu_cam
    enu = rays @ r_enu_cam.T
    el = np.arcsin(np.clip(enu[..., 2], -1, 1))
    az = np.arctan2(enu[..., 0], enu[..., 1])
    beta = 3.912 / lt.visibility_m  # extinction coefficient (Koschmieder), 1/m
    horizon = np.asarray(lt.sky_horizon_bgr)
    zenith = np.asarray(lt.sky_zenith_bgr)
    # sky: horizon -> zenith over ~10 deg, plus a soft glow toward the sun
    g = 1.0 - np.exp(-np.clip(el, 0, None) / math.radians(10.0))
    sky = horizon + g[..., None] * (zenith - horizon)
    sun = np.array(
        [
            math.sin(math.radians(lt.sun_azimuth_deg))
            * math.cos(math.radians(lt.sun_elevation_deg)),
            math.cos(math.radians(lt.sun_azimuth_deg))
            * math.cos(math.radians(lt.sun_elevation_deg)),
            math.sin(math.radians(lt.sun_elevation_deg)),
        ]
    )
    glow = np.clip(enu @ sun, 0, 1) ** 8
    sky = sky + 25.0 * glow[..., None]
    img = sky.copy()
    cam_h = sc.cam_rwy_m[2]
    # tree line: distance and height vary with azimuth; buildings in a few azimuth spans
    az_deg = np.degrees(az)
    n_az = 36000  # 0.01 deg bins: finer than a pixel (0.016 deg at 20 deg HFOV, 1280 px)
    crowns = _periodic_noise(rng, (1, n_az), 0.8)[0]
    tree_h = np.clip(15.0 + 2.5 * _periodic_noise(rng, (1, n_az), 1.0)[0] + 1.2 * crowns, 6, 25)
    tree_d = np.clip(1100.0 + 250.0 * _periodic_noise(rng, (1, n_az), 1.5)[0], 600, 2000)
    top = np.arctan2(np.clip(tree_h - cam_h, 0.5, None), tree_d)
    idx = ((az_deg + 180.0) / 360.0 * n_az).astype(np.int64) % n_az
    tree_top = top[idx]
    tree_dist = tree_d[idx]
    roof = np.full(n_az, -1.0)
    for _ in range(6):
        a0 = rng.integers(0, n_az)
        span = rng.integers(80, 400)
        hb = rng.uniform(6, 14)
        db = rng.uniform(700, 1400)
        roof[np.arange(a0, a0 + span) % n_az] = math.atan2(hb - cam_h, db)
    bld_top = roof[idx]
    tree_mask = (el >= 0) & (el < tree_top)
    bld_mask = (el >= 0) & (el < bld_top) & ~tree_mask
    sun_f = 0.55 + 0.45 * max(0.0, math.sin(math.radians(lt.sun_elevation_deg)))
    tex = _periodic_noise(rng, (h, w), 0.6)
    tcol = np.asarray(lt.tree_bgr) * sun_f * (1.0 + 0.12 * tex[..., None])
    tt = np.exp(-beta * tree_dist)[..., None]
    img = np.where(tree_mask[..., None], tcol * tt + horizon * (1 - tt), img)
    bcol = np.array([150.0, 150.0, 160.0]) * sun_f
    bt = np.exp(-beta * 1000.0)
    img = np.where(bld_mask[..., None], bcol * bt + horizon * (1 - bt), img)
    # ground: where the ray meets the plane z = 0 (runway frame) below the horizon
    ground = el < 0
    d = cam_h / np.tan(np.clip(-el, 1e-4, None))
    t_rwy = camera_from_runway(station)
    ray_rwy = rays @ t_rwy.rot  # camera -> runway directions (rot is cam<-rwy)
    cam_pos_rwy = -t_rwy.rot.T @ t_rwy.trans
    s = cam_pos_rwy[2] / np.clip(-ray_rwy[..., 2], 1e-6, None)
    gp = cam_pos_rwy + s[..., None] * ray_rwy
    on_rwy = (
        ground
        & (gp[..., 0] > 0)
        & (gp[..., 0] < sc.runway_length_m)
        & (np.abs(gp[..., 1]) < sc.runway_width_m / 2)
    )
    stripe = on_rwy & (np.abs(gp[..., 1]) < 0.45) & ((gp[..., 0] % 30.0) < 15.0)
    gcol = np.asarray(lt.ground_bgr) * sun_f * (1.0 + 0.1 * tex[..., None])
    gcol = np.where(on_rwy[..., None], np.array([95.0, 95.0, 98.0]) * sun_f, gcol)
    gcol = np.where(stripe[..., None], np.array([200.0, 200.0, 200.0]) * sun_f, gcol)
    gt = np.exp(-beta * d)[..., None]
    img = np.where(ground[..., None], gcol * gt + horizon * (1 - gt), img)
    sky_mask = (el >= 0) & ~tree_mask & ~bld_mask
    # clouds: periodic texture twice the width, faded toward the horizon
    wt = 2 * w
    cn = _periodic_noise(rng, (h, wt), 1.4)
    thr = 1.2 - 2.0 * lt.cloud_cover
    alpha = np.clip((cn - thr) / 0.8, 0, 1) * 0.85
    if sc.cloud_edge:
        cols = np.arange(wt)
        wob = 6.0 * _periodic_noise(rng, (h, 1), 1.5)
        alpha = np.maximum(alpha, 0.9 * ((cols[None, :] + wob) % wt < 0.8 * w))
    cloud_col = horizon * 1.02 + 12.0
    shade = 1.0 - 0.25 * np.clip(cn - thr, 0, 2) / 2
    delta = (cloud_col * shade[:, :w, None] - img) * sky_mask[..., None]
    fade = np.clip(np.degrees(el) / 1.5, 0, 1)
    alpha = alpha * np.tile(fade, (1, 2))
    psf = sc.sensor.psf_sigma_px
    static = np.asarray(cv2.GaussianBlur(img.astype(np.float32), (0, 0), psf), np.float32)
    alpha32 = cv2.GaussianBlur(alpha.astype(np.float32), (0, 0), psf)
    # vignetting: cos^4 law of the ray angle plus a lens term
    cos_t = rays[..., 2]
    r2 = (1 - cos_t**2) / max(1e-9, 1 - math.cos(math.radians(sc.hfov_deg / 2)) ** 2)
    vig = cos_t**4 * (1.0 - sc.sensor.vignetting * 0.5 * r2)
    return Background(
        static_bgr=static,
        cloud_alpha=np.asarray(alpha32, dtype=np.float32),
        cloud_delta_bgr=np.asarray(
            cv2.GaussianBlur(delta.astype(np.float32), (0, 0), psf), dtype=np.float32
        ),
        vignette=(vig / vig.max()).astype(np.float32),
        haze_bgr=horizon,
    )
