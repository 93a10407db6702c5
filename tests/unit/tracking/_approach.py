"""Synthetic approach fixes for the filter tests: a straight 3 deg approach in the camera
frame, measured like paper B (span noise in pixels -> range noise ~ R^2)."""

from __future__ import annotations

import math

import numpy as np

from service.tracking.output import CameraFix

F_PX = 3630.0  # 20 deg over 1280 px
WINGSPAN_M = 8.5


def true_pos(t_s: float, r0_m: float = 2000.0, speed_mps: float = 30.0) -> np.ndarray:
    """(3,) camera-frame position at t_s: 12 m right, below 3 deg, closing at speed_mps."""
    z = r0_m - speed_mps * t_s
    return np.array([12.0, -0.05 * z, z])


def make_fix(
    pos: np.ndarray, t_s: float, rng: np.random.Generator, sigma_span_px: float = 0.3
) -> CameraFix:
    """A fix whose span and midpoint are perturbed like the chain's (Gaussian in pixels)."""
    r_true = float(np.linalg.norm(pos))
    span = F_PX * WINGSPAN_M / r_true + rng.normal(0.0, sigma_span_px)
    r = F_PX * WINGSPAN_M / span
    u = pos / r_true
    e1 = np.cross(u, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    sig_ang = 0.5 * sigma_span_px / F_PX
    u = u + rng.normal(0.0, sig_ang) * e1 + rng.normal(0.0, sig_ang) * e2
    u /= np.linalg.norm(u)
    sigma_r = r**2 * sigma_span_px / (F_PX * WINGSPAN_M)
    sigma_c = r * sig_ang
    uu = np.outer(u, u)
    cov = sigma_r**2 * uu + sigma_c**2 * (np.eye(3) - uu)
    return CameraFix(t_s, r * u, cov, r, sigma_r)


def fixes(
    n: int, fps: float = 30.0, seed: int = 0, r0_m: float = 2000.0, sigma_span_px: float = 0.3
) -> list[tuple[float, np.ndarray, CameraFix]]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        t = i / fps
        p = true_pos(t, r0_m)
        out.append((t, p, make_fix(p, t, rng, sigma_span_px)))
    return out


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    c = float(a @ b) / float(np.linalg.norm(a) * np.linalg.norm(b))
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))
