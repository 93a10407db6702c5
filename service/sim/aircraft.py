"""Procedural 3D meshes: a light-sport aircraft (and a bird for the distractor scenario).

Body frame: x forward (nose), y right (starboard wing), z down, metres. The origin is the
wing-tip midpoint: the point the tracker measures and truth.csv reports, so the wing tips are
exactly at (0, +-b/2, 0). Proportions follow a typical low-wing light-sport aircraft with an
8.5 m span and scale with the wingspan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

CANOPY_BGR = (60.0, 52.0, 48.0)
TYRE_BGR = (30.0, 30.0, 30.0)
PROP_BGR = (35.0, 35.0, 35.0)
PROP_ALPHA = 0.3


@dataclass(frozen=True, slots=True)
class Mesh:
    """vertices: (V, 3) body frame, m. faces: (F, 3) vertex indices, wound so the normal
    (v1 - v0) x (v2 - v0) points out of closed parts. albedo_bgr: (F, 3) colour 0..255
    (reflectance x 255). alpha: (F,) opacity. two_sided: (F,) True for open surfaces (never
    back-face culled). tips_body_m: (2, 3), left then right wing tip."""

    vertices: FloatArray
    faces: IntArray
    albedo_bgr: FloatArray
    alpha: FloatArray
    two_sided: npt.NDArray[np.bool_]
    tips_body_m: FloatArray


class _Builder:
    def __init__(self) -> None:
        self.v: list[FloatArray] = []
        self.f: list[IntArray] = []
        self.c: list[FloatArray] = []
        self.a: list[FloatArray] = []
        self.t: list[npt.NDArray[np.bool_]] = []
        self.n = 0

    def add(
        self,
        verts: FloatArray,
        faces: IntArray,
        colour: tuple[float, float, float],
        *,
        alpha: float = 1.0,
        closed: bool = True,
        centre: FloatArray | None = None,
    ) -> None:
        """Add a part; faces of a closed part are re-wound to point away from `centre`
        (default: the part's vertex mean), which is outward for the convex-ish parts here."""
        verts = np.asarray(verts, dtype=np.float64)
        faces = np.asarray(faces, dtype=np.int64)
        if closed and len(faces):
            c = verts.mean(axis=0) if centre is None else centre
            tri = verts[faces]
            n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            inward = np.sum(n * (tri.mean(axis=1) - c), axis=1) < 0
            faces = faces.copy()
            faces[inward] = faces[inward][:, [0, 2, 1]]
        self.t.append(np.full(len(faces), not closed))
        self.v.append(verts)
        self.f.append(faces + self.n)
        self.c.append(np.tile(np.asarray(colour, dtype=np.float64), (len(faces), 1)))
        self.a.append(np.full(len(faces), alpha))
        self.n += len(verts)

    def build(self, tips: FloatArray) -> Mesh:
        return Mesh(
            np.vstack(self.v),
            np.vstack(self.f),
            np.vstack(self.c),
            np.concatenate(self.a),
            np.concatenate(self.t),
            tips,
        )


def _loft(sections: list[FloatArray], closed_ends: bool = True) -> tuple[FloatArray, IntArray]:
    """Join K rings of M points each into quads (two triangles) plus end caps."""
    k, m = len(sections), len(sections[0])
    verts = np.vstack(sections)
    faces: list[list[int]] = []
    for i in range(k - 1):
        for j in range(m):
            a, b = i * m + j, i * m + (j + 1) % m
            c, d = a + m, b + m
            faces += [[a, b, d], [a, d, c]]
    if closed_ends:
        for j in range(1, m - 1):
            faces.append([0, j, j + 1])
            base = (k - 1) * m
            faces.append([base, base + j + 1, base + j])
    return verts, np.asarray(faces, dtype=np.int64)


def _airfoil(chord: float, thick: float, x_le: float, y: float, z: float) -> FloatArray:
    """Four-point section (LE, upper, TE, lower) at span station y, 'z down'."""
    return np.array(
        [
            [x_le, y, z],
            [x_le - 0.3 * chord, y, z - 0.6 * thick],
            [x_le - chord, y, z],
            [x_le - 0.3 * chord, y, z + 0.4 * thick],
        ]
    )


@dataclass(frozen=True, slots=True)
class Planform:
    """A tapered surface: span from y0 to half_span (or height, if vertical), chords and
    leading-edge x at root and tip, z (down) at root and tip, thickness at the root; m."""

    half_span: float
    root_chord: float
    tip_chord: float
    thick: float
    x_root_le: float
    x_tip_le: float
    z_root: float
    z_tip: float
    y0: float = 0.0
    vertical: bool = False


def _surface(b: _Builder, pf: Planform, colour: tuple[float, float, float]) -> None:
    """A tapered lifting surface from the root (y=y0) to +-half_span (or up, if vertical)."""
    col = colour
    half_span, root_chord, tip_chord, thick = pf.half_span, pf.root_chord, pf.tip_chord, pf.thick
    x_root_le, x_tip_le, z_root, z_tip, y0 = pf.x_root_le, pf.x_tip_le, pf.z_root, pf.z_tip, pf.y0
    if pf.vertical:
        root = _airfoil(root_chord, thick, x_root_le, 0.0, 0.0)[:, [0, 2, 1]]
        tip = _airfoil(tip_chord, thick, x_tip_le, 0.0, 0.0)[:, [0, 2, 1]]
        root[:, 2] += z_root
        tip[:, 2] += z_tip
        v, f = _loft([root, tip])
        b.add(v, f, col)
        return
    for side in (-1.0, 1.0):
        root = _airfoil(root_chord, thick, x_root_le, side * y0, z_root)
        tip = _airfoil(tip_chord, thick * 0.6, x_tip_le, side * half_span, z_tip)
        v, f = _loft([root, tip])
        b.add(v, f, col)


def _box(b: _Builder, centre: FloatArray, size: FloatArray, colour: tuple[float, ...]) -> None:
    c = np.asarray(centre)
    s = np.asarray(size) / 2
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * s + c
    faces = np.array(
        [
            [0, 1, 3],
            [0, 3, 2],
            [4, 6, 7],
            [4, 7, 5],
            [0, 4, 5],
            [0, 5, 1],
            [2, 3, 7],
            [2, 7, 6],
            [0, 2, 6],
            [0, 6, 4],
            [1, 5, 7],
            [1, 7, 3],
        ]
    )
    b.add(corners, faces, (colour[0], colour[1], colour[2]))


def light_sport_aircraft(
    wingspan_m: float = 8.5,
    colour_bgr: tuple[float, float, float] = (225.0, 225.0, 228.0),
    gear: bool = True,
    prop_disc: bool = True,
    dihedral_deg: float = 5.0,
) -> Mesh:
    """Fuselage, tapered wing with dihedral, tailplane, fin, optional gear and prop disc."""
    s = wingspan_m / 8.5
    half = wingspan_m / 2
    z_root = half * math.tan(math.radians(dihedral_deg))
    bld = _Builder()
    # fuselage: elliptical rings along x (station, half-width, half-height, centre z)
    prof = [
        (2.35, 0.08, 0.08, 0.05),
        (2.2, 0.38, 0.38, 0.05),
        (1.7, 0.52, 0.55, 0.02),
        (0.9, 0.58, 0.66, -0.08),
        (0.0, 0.56, 0.62, -0.05),
        (-1.0, 0.45, 0.48, 0.0),
        (-2.2, 0.30, 0.33, -0.05),
        (-3.3, 0.16, 0.20, -0.12),
        (-3.95, 0.08, 0.12, -0.15),
    ]
    m = 10
    ang = np.linspace(0, 2 * math.pi, m, endpoint=False)
    rings = []
    for x, hw, hh, zc in prof:
        ring = np.column_stack([np.full(m, x), hw * np.cos(ang), zc + z_root - hh * np.sin(ang)])
        rings.append(ring * s)
    v, f = _loft(rings)
    # canopy: upper faces of the cabin stations are glass
    centroids = v[f].mean(axis=1)
    glass = (
        (centroids[:, 0] > 0.0 * s)
        & (centroids[:, 0] < 1.75 * s)
        & (centroids[:, 2] < (z_root - 0.25 * s))
    )
    bld.add(v, f[~glass], colour_bgr)
    bld.add(v, f[glass], CANOPY_BGR)
    # wing (the tips are at mid-chord, z = 0, y = +-b/2 by construction)
    wing = Planform(half, 1.5 * s, 0.9 * s, 0.18 * s, 0.6 * s, 0.45 * s, z_root, 0.0, y0=0.3 * s)
    _surface(bld, wing, colour_bgr)
    # tailplane and fin
    tail = Planform(
        1.35 * s,
        0.75 * s,
        0.5 * s,
        0.08 * s,
        -3.25 * s,
        -3.45 * s,
        z_root - 0.12 * s,
        z_root - 0.14 * s,
        y0=0.05 * s,
    )
    _surface(bld, tail, colour_bgr)
    fin = Planform(
        0.0,
        1.0 * s,
        0.55 * s,
        0.08 * s,
        -3.0 * s,
        -3.55 * s,
        z_root - 0.2 * s,
        z_root - 1.25 * s,
        vertical=True,
    )
    _surface(bld, fin, colour_bgr)
    if gear:
        for y in (-0.85 * s, 0.85 * s):
            _box(
                bld,
                np.array([0.05 * s, y * 0.75, z_root + 0.45 * s]),
                np.array([0.08 * s, 0.05 * s, 0.6 * s]),
                colour_bgr,
            )
            _box(
                bld,
                np.array([0.05 * s, y, z_root + 0.82 * s]),
                np.array([0.42 * s, 0.14 * s, 0.42 * s]),
                TYRE_BGR,
            )
        _box(
            bld,
            np.array([1.75 * s, 0.0, z_root + 0.55 * s]),
            np.array([0.06 * s, 0.05 * s, 0.6 * s]),
            colour_bgr,
        )
        _box(
            bld,
            np.array([1.75 * s, 0.0, z_root + 0.82 * s]),
            np.array([0.36 * s, 0.12 * s, 0.36 * s]),
            TYRE_BGR,
        )
    if prop_disc:
        n = 16
        a2 = np.linspace(0, 2 * math.pi, n, endpoint=False)
        disc = np.vstack(
            [
                [2.4 * s, 0.0, z_root + 0.05 * s],
                np.column_stack(
                    [
                        np.full(n, 2.4 * s),
                        0.85 * s * np.cos(a2),
                        z_root + 0.05 * s + 0.85 * s * np.sin(a2),
                    ]
                ),
            ]
        )
        faces = np.array([[0, 1 + j, 1 + (j + 1) % n] for j in range(n)])
        bld.add(disc, faces, PROP_BGR, alpha=PROP_ALPHA, closed=False)
    tips = np.array([[0.0, -half, 0.0], [0.0, half, 0.0]])
    return bld.build(tips)


def bird(span_m: float, flap_rad: float, colour_bgr: tuple[float, float, float]) -> Mesh:
    """A gull-sized bird: a body and two wings raised by flap_rad (flapping)."""
    bld = _Builder()
    half = span_m / 2
    L = span_m * 0.45
    _box(bld, np.zeros(3), np.array([L, span_m * 0.1, span_m * 0.1]), colour_bgr)
    for side in (-1.0, 1.0):
        tip = np.array([-0.05 * L, side * half * math.cos(flap_rad), -half * math.sin(flap_rad)])
        wing = np.array([[0.15 * L, 0.0, 0.0], [-0.2 * L, 0.0, 0.0], tip])
        bld.add(wing, np.array([[0, 1, 2]]), colour_bgr, closed=False)
    return bld.build(np.array([[0.0, -half, 0.0], [0.0, half, 0.0]]))
