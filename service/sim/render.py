"""The frame renderer: aircraft over the precomputed scene, then the camera's own effects.

Per frame (all in float32 grey levels):
1. scene = static background + drifting clouds (periodic texture, sub-pixel shift);
2. sub-pixel camera jitter (first-order shift of the scene, S - j . grad S; the same shift
   moves the aircraft's vertices exactly);
3. the aircraft (and birds) rasterized only in their bounding region, supersampled S x S
   with exact sample-centre coverage (service.sim.raster), box-averaged, blurred by the PSF
   and composited with premultiplied alpha; vertices go through
   service.geometry.pinhole.project_points so the lens distortion is the tracker's model;
4. vignetting times a slow illumination drift and the camera's gain steps (`gain_at`);
5. sensor noise: read noise plus shot noise (variance proportional to signal), unit normals
   from a seeded pool at a random offset per frame;
6. quantisation to uint8 BGR. Codec compression happens in the video writer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from calibration.camera_file import CameraIntrinsics
from calibration.station import Station
from service.geometry.pinhole import project_points
from service.sim.aircraft import Mesh, bird, light_sport_aircraft
from service.sim.background import Background, build_background
from service.sim.raster import box_downsample, rasterize
from service.sim.scenario import AircraftState, Scenario, state_at
from service.sim.site import build_camera, build_station, camera_from_runway, runway_axes_enu

FloatArray = npt.NDArray[np.float64]
U8Array = npt.NDArray[np.uint8]
F32Array = npt.NDArray[np.float32]

ENU_FROM_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
MAX_SAMPLES = 250_000  # supersampled pixels per object region
BIRD_SPAN_M = 0.9
NOISE_POOL = 3  # full frames of unit normal deviates
NOISE_PAD = 16  # extra rows/columns per pool frame for random offsets


@dataclass(frozen=True, slots=True)
class FrameTruth:
    """Exact truth of one rendered frame (camera frame x right, y down, z forward).

    pos_cam_m: (3,) wing-tip midpoint. tips_uv: (2, 2) distorted pixel coordinates of the
    left and right wing tips (no jitter). visible: every vertex of the aircraft is in front
    of the camera and inside the image. yaw_rel_los_deg: angle between the nose and the
    direction to the camera, horizontal (0 = nose toward the camera).
    """

    frame: int
    t_s: float
    pos_cam_m: FloatArray
    range_m: float
    visible: bool
    span_px: float
    tips_uv: FloatArray
    heading_deg: float
    pitch_deg: float
    bank_deg: float
    yaw_rel_los_deg: float
    pos_rwy_m: FloatArray
    jitter_uv: tuple[float, float]


def r_ned_from_body(heading_deg: float, pitch_deg: float, bank_deg: float) -> FloatArray:
    """Aerospace z-y-x Euler rotation (yaw, pitch, roll), body (x fwd, y right, z down)."""
    y, p, r = (math.radians(a) for a in (heading_deg, pitch_deg, bank_deg))
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    return np.asarray(rz @ ry @ rx, dtype=np.float64)


class Renderer:
    """Renders frame i of a scenario (random access, deterministic per seed and frame)."""

    def __init__(self, sc: Scenario) -> None:
        self.sc = sc
        self.cam: CameraIntrinsics = build_camera(sc)
        self.station: Station = build_station(sc)
        self._prep: _Prepared | None = None  # the scene, built on the first render()
        self.mesh: Mesh = light_sport_aircraft(sc.wingspan_m, sc.colour_bgr, sc.gear, sc.prop_disc)
        self._t_cam_rwy = camera_from_runway(self.station)
        axes = runway_axes_enu(self.station.runway.heading_deg)
        # camera <- ENU at the threshold (exact: via the rigid runway transform)
        self._r_cam_enu = self._t_cam_rwy.rot @ axes
        lt = sc.lighting
        az, el = math.radians(lt.sun_azimuth_deg), math.radians(lt.sun_elevation_deg)
        sun_enu = np.array([math.sin(az) * math.cos(el), math.cos(az) * math.cos(el), math.sin(el)])
        self._sun_cam = self._r_cam_enu @ sun_enu
        self._up_cam = self._r_cam_enu @ np.array([0.0, 0.0, 1.0])
        self._beta = 3.912 / lt.visibility_m
        rng = np.random.default_rng([sc.seed, 202])
        self._jit = (rng.uniform(0.4, 4.0, (2, 3)), rng.uniform(0, 2 * math.pi, (2, 3)))
        self._drift_phase = float(rng.uniform(0, 2 * math.pi))
        self._birds = [
            (
                float(rng.uniform(0, max(1.0, sc.duration_s - 5))),
                float(rng.uniform(60, 250)),
                float(rng.uniform(-0.08, 0.03)),
                float(rng.choice([-1.0, 1.0])),
                float(rng.uniform(9, 15)),
            )
            for _ in range(sc.birds)
        ]
        self._pool_seed = int(rng.integers(2**31))

    @property
    def prep(self) -> _Prepared:
        """Background, noise pool and per-pixel maps (about 1-3 s to build at 720p)."""
        if self._prep is None:
            self._prep = _prepare(
                self.sc, build_background(self.sc, self.cam, self.station), self._pool_seed
            )
        return self._prep

    @property
    def bg(self) -> Background:
        return self.prep.bg

    @property
    def n_frames(self) -> int:
        return self.sc.n_frames

    def jitter_uv(self, t_s: float) -> tuple[float, float]:
        periods, phases = self._jit
        amp = self.sc.sensor.jitter_px / math.sqrt(1.5)
        ju = amp * float(np.sum(np.sin(2 * math.pi * t_s / periods[0] + phases[0])))
        jv = amp * float(np.sum(np.sin(2 * math.pi * t_s / periods[1] + phases[1])))
        return ju, jv

    def truth(self, frame: int) -> FrameTruth:
        t_s = frame / self.sc.fps
        st = state_at(self.sc, t_s)
        pos_cam, r_cam_body = self._pose_cam(st)
        verts = self.mesh.vertices @ r_cam_body.T + pos_cam
        tips = self.mesh.tips_body_m @ r_cam_body.T + pos_cam
        w, h = self.cam.image_size_wh
        visible = bool(np.all(verts[:, 2] > 0.5))
        if np.all(tips[:, 2] > 0.5):
            tips_uv = project_points(self.cam, tips)
        else:
            tips_uv = np.full((2, 2), np.nan)
        if visible:
            uv = project_points(self.cam, verts)
            visible = bool(np.all((uv >= -0.5) & (uv <= np.array([w - 0.5, h - 0.5]))))
        nose_enu = (self._r_cam_enu.T @ r_cam_body) @ np.array([1.0, 0.0, 0.0])
        to_cam_enu = -(self._r_cam_enu.T @ pos_cam)
        yaw = math.degrees(
            math.atan2(
                nose_enu[0] * to_cam_enu[1] - nose_enu[1] * to_cam_enu[0],
                nose_enu[0] * to_cam_enu[0] + nose_enu[1] * to_cam_enu[1],
            )
        )
        return FrameTruth(
            frame=frame,
            t_s=t_s,
            pos_cam_m=pos_cam,
            range_m=float(np.linalg.norm(pos_cam)),
            visible=visible,
            span_px=float(np.linalg.norm(tips_uv[1] - tips_uv[0])),
            tips_uv=tips_uv,
            heading_deg=st.heading_deg,
            pitch_deg=st.pitch_deg,
            bank_deg=st.bank_deg,
            yaw_rel_los_deg=yaw,
            pos_rwy_m=st.pos_rwy_m,
            jitter_uv=self.jitter_uv(t_s),
        )

    def _pose_cam(self, st: AircraftState) -> tuple[FloatArray, FloatArray]:
        pos_cam = self._t_cam_rwy.apply(st.pos_rwy_m[None, :])[0]
        r_enu_body = ENU_FROM_NED @ r_ned_from_body(st.heading_deg, st.pitch_deg, st.bank_deg)
        return pos_cam, self._r_cam_enu @ r_enu_body

    def render(self, frame: int) -> tuple[U8Array, FrameTruth]:
        """(H, W, 3) uint8 BGR image of frame `frame` and its truth."""
        sc = self.sc
        t_s = frame / sc.fps
        truth = self.truth(frame)
        ju, jv = truth.jitter_uv
        scene = self._scene(t_s, ju, jv)
        st = state_at(sc, t_s)
        pos_cam, r_cam_body = self._pose_cam(st)
        self._draw_mesh(scene, self.mesh, r_cam_body, pos_cam, (ju, jv))
        for k, bird_path in enumerate(self._birds):
            self._draw_bird(scene, t_s, k, bird_path, (ju, jv))
        drift = 1.0 + sc.lighting.drift_amplitude * math.sin(
            2 * math.pi * t_s / sc.lighting.drift_period_s + self._drift_phase
        )
        gain = drift * gain_at(sc.sensor.gain_steps, t_s)
        scene = np.asarray(cv2.multiply(scene, self.prep.vig3, scale=gain), dtype=np.float32)
        self._add_noise(scene, frame)
        # scene >= 0 everywhere (darkest surfaces ~ 20 DN), so |x| rounding == rounding
        return np.asarray(cv2.convertScaleAbs(scene), dtype=np.uint8), truth

    def _scene(self, t_s: float, ju: float, jv: float) -> F32Array:
        """Static background shifted by the jitter, plus the drifting cloud layer.

        A sub-pixel shift by (ju, jv) is applied to first order, S(x - j) = S - j . grad S:
        exact to within 1 % of a grey level for |j| < 0.3 px on the PSF-blurred scene, and
        four times cheaper than a bilinear warp of the whole frame.
        """
        w = self.cam.image_size_wh[0]
        scene = np.asarray(cv2.scaleAdd(self.prep.grad_u, -ju, self.bg.static_bgr), np.float32)
        cv2.scaleAdd(self.prep.grad_v, -jv, scene, dst=scene)
        tex = self.bg.cloud_alpha
        wt = tex.shape[1]
        off = (self.sc.lighting.cloud_drift_px_s * t_s - ju) % wt
        k = int(off)
        f = float(off - k)
        r0, r1 = self.prep.sky_rows
        if r1 > r0:
            a0 = _wrap_cols(tex[r0:r1], k, w)
            a1 = _wrap_cols(tex[r0:r1], (k + 1) % wt, w)
            a = np.asarray(cv2.addWeighted(a0, 1.0 - f, a1, f, 0.0), dtype=np.float32)
            scene[r0:r1] += a[..., None] * self.bg.cloud_delta_bgr[r0:r1]
        return scene

    def _add_noise(self, scene: F32Array, frame: int) -> None:
        """Read + shot noise: sigma^2 = read^2 + gain * signal (grey levels).

        Unit normal deviates come from a pool of NOISE_POOL full frames generated once with
        the run's seed; each frame takes one at a random offset (and sign), so every frame's
        noise is white Gaussian and frame-to-frame draws are decorrelated, at a fraction of
        the cost of drawing 2.8 million normals per frame.
        """
        sn = self.sc.sensor
        rng = np.random.default_rng([self.sc.seed, 404, frame])
        k = int(rng.integers(len(self.prep.pool)))
        dy, dx = (int(v) for v in rng.integers(0, NOISE_PAD, 2))
        h, w = scene.shape[:2]
        unit = self.prep.pool[k][dy : dy + h, dx : dx + w]
        var = cv2.scaleAdd(scene, sn.shot_gain_dn, self.prep.read_var)
        sigma = np.asarray(cv2.sqrt(var), dtype=np.float32)
        if rng.random() < 0.5:
            sigma = -sigma
        cv2.accumulateProduct(sigma, unit, scene)

    def _shade(
        self, verts_cam: FloatArray, mesh: Mesh, dist_m: float
    ) -> tuple[npt.NDArray[np.int64], FloatArray]:
        """Faces to draw (back faces of closed parts culled) and their apparent BGR radiance:
        Lambert sun + sky dome + ground bounce on the albedo, then aerial haze
        (Koschmieder: transmission exp(-3.912 d / visibility))."""
        tri = verts_cam[mesh.faces]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        facing = np.sum(n * tri.mean(axis=1), axis=1) < 0
        idx = np.flatnonzero(facing | mesh.two_sided)
        n = np.where(facing[:, None], n, -n)[idx]  # two-sided faces turn toward the camera
        lt = self.sc.lighting
        up = n @ self._up_cam
        irr = (
            lt.sun_irradiance * np.clip(n @ self._sun_cam, 0, None)
            + lt.sky_irradiance * (0.55 + 0.45 * up)
            + 0.09 * lt.sky_irradiance * np.clip(-up, 0, None)
        )
        rad = mesh.albedo_bgr[idx] / 255.0 * irr[:, None]
        tr = math.exp(-self._beta * dist_m)
        return idx, np.asarray(rad * tr + self.bg.haze_bgr * (1 - tr), dtype=np.float64)

    def _draw_mesh(
        self,
        scene: F32Array,
        mesh: Mesh,
        r_cam_body: FloatArray,
        pos_cam: FloatArray,
        jitter: tuple[float, float],
    ) -> None:
        verts = mesh.vertices @ r_cam_body.T + pos_cam
        if np.any(verts[:, 2] < 0.5):
            return
        uv = project_points(self.cam, verts) + np.asarray(jitter)
        w, h = self.cam.image_size_wh
        psf = self.sc.sensor.psf_sigma_px
        margin = math.ceil(3 * psf) + 2
        x0 = max(math.floor(uv[:, 0].min()) - margin, 0)
        y0 = max(math.floor(uv[:, 1].min()) - margin, 0)
        x1 = min(math.ceil(uv[:, 0].max()) + margin, w - 1)
        y1 = min(math.ceil(uv[:, 1].max()) + margin, h - 1)
        if x1 <= x0 or y1 <= y0:
            return
        rw, rh = x1 - x0 + 1, y1 - y0 + 1
        s = int(max(2, min(16, math.sqrt(MAX_SAMPLES / (rw * rh)))))
        # sample (i, j) of the S-times grid sits at pixel coordinate x0 - 0.5 + (j + 0.5) / S
        xy = (uv - np.array([x0, y0]) + 0.5) * s - 0.5
        faces, colours = self._shade(verts, mesh, float(np.linalg.norm(pos_cam)))
        tri = mesh.faces[faces]
        col, cov = rasterize(
            xy[tri], 1.0 / verts[:, 2][tri], colours, mesh.alpha[faces], (rh * s, rw * s)
        )
        col = box_downsample(col, s)
        cov = box_downsample(cov, s)
        col = np.asarray(cv2.GaussianBlur(col, (0, 0), psf), dtype=np.float32)
        cov = np.asarray(cv2.GaussianBlur(cov, (0, 0), psf), dtype=np.float32)
        roi = scene[y0 : y1 + 1, x0 : x1 + 1]
        roi *= (1 - cov)[..., None]
        roi += col

    def bird_position(
        self, t_s: float, path: tuple[float, float, float, float, float]
    ) -> FloatArray | None:
        """(3,) camera-frame position of a bird at t_s, or None when it is not in the scene."""
        t0, depth, el, side, speed = path
        dt = t_s - t0
        if dt < 0 or dt > 40:
            return None
        half_w = depth * math.tan(math.radians(self.sc.hfov_deg / 2)) * 1.1
        x = side * (-half_w + speed * dt)
        if abs(x) > half_w:
            return None
        return np.array([x, el * depth, depth])

    def birds_in_view(self, frame: int) -> list[tuple[int, FloatArray, FloatArray]]:
        """Birds drawn in `frame`: (index, camera-frame position (3,), pixel (2,))."""
        t_s = frame / self.sc.fps
        out = []
        for k, path in enumerate(self._birds):
            pos = self.bird_position(t_s, path)
            if pos is not None:
                out.append((k, pos, project_points(self.cam, pos[None, :])[0]))
        return out

    def _draw_bird(
        self,
        scene: F32Array,
        t_s: float,
        k: int,
        path: tuple[float, float, float, float, float],
        jitter: tuple[float, float],
    ) -> None:
        """Bird k: enters at time t0, depth m, elevation slope el, from side, speed m/s."""
        pos = self.bird_position(t_s, path)
        if pos is None:
            return
        dt = t_s - path[0]
        side = path[3]
        flap = 0.5 * math.sin(2 * math.pi * 3.5 * dt + k)
        # body x along the flight direction, body z (down) along camera y (down)
        r = np.column_stack([[side, 0.0, 0.0], [0.0, 0.0, -side], [0.0, 1.0, 0.0]])
        mesh = bird(BIRD_SPAN_M, flap, (45.0, 45.0, 50.0))
        self._draw_mesh(scene, mesh, r, pos, jitter)


@dataclass(frozen=True, slots=True)
class _Prepared:
    """Per-run precomputation. pool: NOISE_POOL x (H+pad, W+pad, 3) unit normals. grad_u,
    grad_v: (H, W, 3) central-difference gradients of the static scene. read_var, vig3:
    (H, W, 3). sky_rows: the row span holding sky (where clouds are drawn)."""

    bg: Background
    pool: list[F32Array]
    grad_u: F32Array
    grad_v: F32Array
    read_var: F32Array
    vig3: F32Array
    sky_rows: tuple[int, int]


def gain_at(steps: tuple[tuple[float, float], ...], t_s: float) -> float:
    """The camera's gain at t_s: that of the last step at or before t_s, 1.0 before any."""
    gain = 1.0
    for t0, g in steps:
        if t_s >= t0:
            gain = g
    return gain


def _prepare(sc: Scenario, bg: Background, seed: int) -> _Prepared:
    h, w = bg.static_bgr.shape[:2]
    rng = np.random.default_rng([sc.seed, seed])
    pool = [
        rng.standard_normal((h + NOISE_PAD, w + NOISE_PAD, 3), dtype=np.float32)
        for _ in range(NOISE_POOL)
    ]
    gu = cv2.Sobel(bg.static_bgr, cv2.CV_32F, 1, 0, ksize=1, scale=0.5)
    gv = cv2.Sobel(bg.static_bgr, cv2.CV_32F, 0, 1, ksize=1, scale=0.5)
    rows = np.flatnonzero(np.any(bg.cloud_delta_bgr != 0, axis=(1, 2)))
    return _Prepared(
        bg=bg,
        pool=pool,
        grad_u=np.asarray(gu, dtype=np.float32),
        grad_v=np.asarray(gv, dtype=np.float32),
        read_var=np.full((h, w, 3), sc.sensor.read_noise_dn**2, np.float32),
        vig3=np.ascontiguousarray(np.repeat(bg.vignette[..., None], 3, axis=2)),
        sky_rows=(int(rows[0]), int(rows[-1]) + 1) if len(rows) else (0, 0),
    )


def _wrap_cols(tex: F32Array, k: int, w: int) -> F32Array:
    """Columns k .. k+w-1 of a periodic texture (wrapping)."""
    wt = tex.shape[1]
    if k + w <= wt:
        return tex[:, k : k + w]
    return np.concatenate([tex[:, k:], tex[:, : k + w - wt]], axis=1)
