"""Target selection: which foreground component is the aircraft (paper B section 2.1, step 3).

Not merely the largest blob: a candidate is scored by its shape (a wing line is long and
thin), by a size consistent with the wingspan at a plausible range, by its contrast mass and,
once tracking, by its agreement with the predicted position and span.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from service.vision import kernels
from service.vision.foreground import ForegroundMask
from service.vision.sampling import sample_grid
from service.vision.small_stats import median_small

FloatArray = npt.NDArray[np.float64]

# Components examined per frame, largest contrast mass first (clouds can break into many).
MAX_COMPONENTS = 16
# Score bonus of a candidate that agrees with a tentative track.
PREFER_BONUS = 2.0
# _drop_specks: components up to this size are found from neighbour counts, not labelling.
SPECK_FILTER_MAX_PX = 3
# The components are labelled from the mask's pixels alone (kernels.link_labels) while they
# are at most this fraction of the window (beyond, a labelling pass over the window is the
# faster: ~0.17 us a pixel in clustered masks against ~2.2 ns a window pixel).
SPARSE_LABEL_FRACTION = 100
_BOX_3X3 = np.ones((3, 3), np.uint8)
# find_candidates' span bound, relaxed for the rounding of the tips' means.
SPAN_BOUND_SLACK = 1.0 - 1e-9
# best_candidate's bound on a score, raised for rounding (scores are of order 1-30).
SCORE_BOUND_MARGIN = 1e-9


@dataclass(frozen=True, slots=True)
class Candidate:
    """One foreground component, in full-frame pixel coordinates.

    bbox_xyxy: integer box (x1, y1 exclusive). crude_tips_uv: (2, 2) the extreme pixels along
    the major axis, row 0 the left-most. span_px: their distance. thickness_px: extent across
    the axis. mass: sum of |diff| over the component (grey levels x pixels). pixels_uv: (N, 2)
    the component's pixel centres.
    """

    bbox_xyxy: tuple[int, int, int, int]
    crude_tips_uv: FloatArray
    span_px: float
    thickness_px: float
    mass: float
    peak: float
    pixels_uv: FloatArray

    @property
    def centre_uv(self) -> FloatArray:
        return np.asarray(self.crude_tips_uv.mean(axis=0), dtype=np.float64)

    @property
    def aspect(self) -> float:
        return self.span_px / max(self.thickness_px, 1.0)


@dataclass(frozen=True, slots=True)
class Expectation:
    """What the track predicts: centre (u, v), span, gate radius and position slack, pixels."""

    centre_uv: FloatArray
    span_px: float
    radius_px: float
    slack_px: float = 4.0
    max_span_ratio: float = 2.0


def _ends(pix: FloatArray, d: FloatArray, axis: FloatArray) -> FloatArray:
    """(2, 2) the two ends of the pixel cloud along axis: the mean of the pixels within
    half a pixel of the extreme projections."""
    s = d @ axis
    lo, hi = float(s.min()), float(s.max())
    return np.array([pix[s <= lo + 0.5].mean(axis=0), pix[s >= hi - 0.5].mean(axis=0)])


def _principal_extremes(pix: FloatArray) -> tuple[FloatArray, float, float]:
    """(N, 2) pixels -> crude tips (2, 2) along the major axis, span and thickness in pixels."""
    mean = pix.mean(axis=0)
    d = pix - mean
    if len(pix) >= 2:
        cov = d.T @ d / len(pix)
        w, v = np.linalg.eigh(cov)
        axis = v[:, int(np.argmax(w))]
    else:
        axis = np.array([1.0, 0.0])
    if axis[0] < 0:
        axis = -axis
    tips = _ends(pix, d, axis)
    # Re-derive the axis from the ends (dihedral wings bend the principal axis away).
    e = tips[1] - tips[0]
    n_e = float(np.hypot(e[0], e[1]))
    if n_e > 0:
        e = e / n_e
        tips = _ends(pix, d, e)
    normal = np.array([-e[1], e[0]])
    t = d @ normal
    span = float(np.hypot(*(tips[1] - tips[0]))) + 1.0
    thickness = float(t.max() - t.min()) + 1.0
    if tips[0, 0] > tips[1, 0]:
        tips = tips[::-1].copy()
    return np.asarray(tips, dtype=np.float64), span, thickness


def _drop_specks(mask: npt.NDArray[np.uint8], min_pixels: int) -> npt.NDArray[np.uint8]:
    """The mask (0/255) without its 8-connected components of fewer than min_pixels pixels.

    Up to 3 pixels from the neighbour counts (a few 3x3 filters instead of a labelling pass
    and a per-pixel gather): a pixel with no 8-neighbour is a component of one; one with a
    single neighbour that itself has a single neighbour, of two; any other, of three or more.
    """
    if min_pixels <= 1:
        return mask
    if min_pixels > SPECK_FILTER_MAX_PX:
        n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        if n <= 1:
            return mask
        keep = stats[:, cv2.CC_STAT_AREA] >= min_pixels
        keep[0] = False
        labels_i32 = np.asarray(labels, dtype=np.int32)
        return np.where(keep[labels_i32], np.uint8(255), np.uint8(0)).astype(np.uint8)
    if min_pixels == 3 and kernels.enabled():
        return kernels.drop_specks3(mask)  # the same in one compiled pass (bit-identical)
    on = cv2.threshold(mask, 0, 1, cv2.THRESH_BINARY)[1]
    # count: the pixel itself and its mask neighbours (0 off the mask), 0..9.
    count = cv2.boxFilter(on, -1, (3, 3), normalize=False, borderType=cv2.BORDER_CONSTANT)
    count = cv2.multiply(count, on)
    two_plus = cv2.threshold(count, 1, 255, cv2.THRESH_BINARY)[1]
    if min_pixels == 2:
        return np.asarray(two_plus, dtype=np.uint8)
    three_plus = cv2.threshold(count, 2, 255, cv2.THRESH_BINARY)[1]
    # A pixel with one neighbour belongs to 3+ pixels when that neighbour has more than one.
    near_three = cv2.threshold(cv2.dilate(count, _BOX_3X3), 2, 255, cv2.THRESH_BINARY)[1]
    kept = cv2.bitwise_or(three_plus, cv2.bitwise_and(two_plus, near_three))
    return np.asarray(kept, dtype=np.uint8)


def find_candidates(
    fg: ForegroundMask,
    min_pixels: int,
    high_threshold: float,
    link_px: int,
    min_span_px: float = 0.0,
) -> list[Candidate]:
    """Connected components of the mask (joined over gaps up to link_px) worth measuring.

    A component is kept when it has at least min_pixels mask pixels and one pixel whose
    |diff| exceeds high_threshold (hysteresis against noise). min_span_px: a component
    whose pixels' box diagonal + 1 is shorter cannot have that span (its crude tips lie in
    the box) and is not measured (score_candidate would reject it; the components examined
    are still the MAX_COMPONENTS strongest, so the choice among the others does not change:
    a gated window holds a dozen noise blobs, each as costly as the aircraft). The mask is
    sparse: after the
    labelling of the joined mask, everything is done on the list of its pixels (a joined
    component is the union of the link squares around its pixels, so its box is theirs
    grown by half the square, within the window).
    """
    comps = _components(fg, min_pixels, high_threshold, link_px)
    out: list[Candidate] = []
    for comp in comps:
        if comp.diagonal_px + 1.0 < min_span_px * SPAN_BOUND_SLACK:
            continue
        out.append(comp.candidate())
        if len(out) >= MAX_COMPONENTS:
            break
    return out


@dataclass(frozen=True, slots=True)
class _Component:
    """One component of the joined mask, before it is measured: its mask pixels (window
    coordinates, raster order), their |diff|, their box (x0, y0, x1, y1 inclusive) and
    what bounds its score cheaply."""

    xs: npt.NDArray[np.int32]
    ys: npt.NDArray[np.int32]
    absd: npt.NDArray[np.float32]
    origin_xy: tuple[int, int]
    window_wh: tuple[int, int]
    link_half_px: int
    pix_box: tuple[int, int, int, int]
    mass: float
    peak: float

    @property
    def diagonal_px(self) -> float:
        """The diagonal of the pixels' box (inclusive corners), pixels."""
        a0, b0, a1, b1 = self.pix_box
        return math.hypot(a1 - a0, b1 - b0)

    def candidate(self) -> Candidate:
        """The measured candidate (principal axis, crude tips, box)."""
        ox, oy = self.origin_xy
        ww, hh = self.window_wh
        r = self.link_half_px
        cx, cy = self.xs, self.ys
        a0, b0, a1, b1 = self.pix_box
        x0, y0 = max(0, a0 - r), max(0, b0 - r)
        x1, y1 = min(ww, a1 + r + 1), min(hh, b1 + r + 1)
        pix = np.column_stack([cx + ox, cy + oy]).astype(np.float64)
        tips, span, thick = _principal_extremes(pix)
        box = (x0 + ox, y0 + oy, x1 + ox, y1 + oy)
        return Candidate(box, tips, span, thick, self.mass, self.peak, pix)


def _components(
    fg: ForegroundMask, min_pixels: int, high_threshold: float, link_px: int
) -> list[_Component]:
    """The joined mask's components holding a pixel above high_threshold and at least
    min_pixels mask pixels, strongest peak first (at most MAX_COMPONENTS examined)."""
    k = max(1, link_px) | 1
    clean = _drop_specks(fg.mask, min_pixels)
    pts = cv2.findNonZero(clean)
    if pts is None:
        return []
    xy = np.asarray(pts, dtype=np.int32).reshape(-1, 2)  # (N, 2) x, y in raster order
    xs, ys = xy[:, 0], xy[:, 1]
    if len(xs) <= clean.size // SPARSE_LABEL_FRACTION and kernels.enabled():
        # The same labels from the mask's pixels alone (service.vision.kernels.link_labels).
        n, lab = kernels.link_labels(xs, ys, clean.shape, k // 2)
    else:
        linked = cv2.dilate(clean, np.ones((k, k), np.uint8)) if k > 1 else clean
        n, labels = cv2.connectedComponents(linked, connectivity=8, ltype=cv2.CV_32S)
        lab = np.asarray(labels, dtype=np.int32)[ys, xs]
    if n <= 1:
        return []
    absd = np.abs(fg.diff[ys, xs])  # (N,) float32
    # Hysteresis: only components holding a pixel above the high threshold, strongest first.
    strong = absd > high_threshold
    peaks = np.zeros(n, np.float32)
    np.maximum.at(peaks, lab[strong].astype(np.intp), absd[strong])
    peaks[0] = 0.0
    order = [int(i) for i in np.argsort(-peaks)[:MAX_COMPONENTS] if peaks[i] > 0]
    hh, ww = fg.mask.shape
    out: list[_Component] = []
    for i in order:
        sel = lab == i
        cx, cy = xs[sel], ys[sel]
        if len(cx) < min_pixels:
            continue
        vals = absd[sel]
        pix_box = (int(cx.min()), int(cy.min()), int(cx.max()), int(cy.max()))
        out.append(
            _Component(
                cx, cy, vals, fg.origin_xy, (ww, hh), k // 2, pix_box,
                float(vals.sum()), float(vals.max()),
            )
        )  # fmt: skip
    return out


def score_candidate(
    c: Candidate,
    span_range_px: tuple[float, float],
    expect: Expectation | None,
    high_threshold: float = 1.0,
) -> float | None:
    """Higher is better; None when the candidate cannot be the aircraft."""
    lo, hi = span_range_px
    if not lo <= c.span_px <= hi:
        return None
    # A sharp, contrasted, elongated object scores high; broad faint residuals score low.
    score = (
        0.5 * math.log(max(c.mass, 1.0))
        + 3.0 * math.log(max(c.peak, 1e-3) / max(high_threshold, 1e-3))
        + 2.0 * min(c.aspect, 6.0) / 6.0
    )
    if expect is not None:
        dist = float(np.hypot(*(c.centre_uv - expect.centre_uv)))
        if dist > expect.radius_px:
            return None
        size_ratio = math.log(c.span_px / max(expect.span_px, 1.0))
        if abs(size_ratio) > math.log(expect.max_span_ratio):
            return None
        score -= 4.0 * (dist / expect.radius_px) ** 2 + 8.0 * size_ratio**2
    return score


def select_target(
    cands: list[Candidate],
    span_range_px: tuple[float, float],
    expect: Expectation | None,
    high_threshold: float = 1.0,
    prefer: Expectation | None = None,
) -> Candidate | None:
    """The best-scoring candidate, or None when none is plausible.

    expect: a hard gate (a confirmed track); prefer: a soft one (a tentative track): a
    candidate that agrees with it gets PREFER_BONUS, the others still compete.
    """
    best: Candidate | None = None
    best_score = -math.inf
    for c in cands:
        s = score_candidate(c, span_range_px, expect, high_threshold)
        if s is not None and prefer is not None:
            agrees = score_candidate(c, span_range_px, prefer, high_threshold)
            if agrees is not None:
                s += PREFER_BONUS
        if s is not None and s > best_score:
            best, best_score = c, s
    return best


def best_candidate(  # noqa: PLR0917 - find_candidates' and select_target's inputs
    fg: ForegroundMask,
    min_pixels: int,
    high_threshold: float,
    link_px: int,
    min_span_px: float,
    span_range_px: tuple[float, float],
    expect: Expectation | None,
    prefer: Expectation | None = None,
) -> Candidate | None:
    """select_target(find_candidates(fg, ...), ...), measuring only what can still win.

    A component's score is bounded by what needs no principal axis (its mass and peak, the
    largest shape term, PREFER_BONUS with a prefer): components are measured in the order
    of that bound until the bound falls below the best score found. The same candidate as
    select_target's (ties to the earlier one in find_candidates' order): a whole-frame
    search holds a dozen cloud and noise blobs, each as costly to measure as the aircraft.
    """
    comps = [
        (j, c)
        for j, c in enumerate(_components(fg, min_pixels, high_threshold, link_px))
        if not c.diagonal_px + 1.0 < min_span_px * SPAN_BOUND_SLACK
    ][:MAX_COMPONENTS]
    bonus = PREFER_BONUS if prefer is not None else 0.0
    bounds = [(_score_bound(c, high_threshold) + bonus, j, c) for j, c in comps]
    bounds.sort(key=lambda b: (-b[0], b[1]))
    best: Candidate | None = None
    best_score, best_j = -math.inf, -1
    for bound, j, comp in bounds:
        if bound < best_score:
            break
        cand = comp.candidate()
        s = score_candidate(cand, span_range_px, expect, high_threshold)
        if s is None:
            continue
        agrees = prefer is not None and (
            score_candidate(cand, span_range_px, prefer, high_threshold) is not None
        )
        if agrees:
            s += PREFER_BONUS
        if s > best_score or (s == best_score and j < best_j):
            best, best_score, best_j = cand, s, j
    return best


def _score_bound(c: _Component, high_threshold: float) -> float:
    """score_candidate's largest possible value for c (before a prefer bonus): its terms in
    the same order, the shape term at its maximum, plus a margin for the rounding."""
    return (
        0.5 * math.log(max(c.mass, 1.0))
        + 3.0 * math.log(max(c.peak, 1e-3) / max(high_threshold, 1e-3))
        + 2.0
    ) + SCORE_BOUND_MARGIN


# Fuselage test: across-integrated contrast near the tips' midpoint vs along the wing.
# The fuselage peak is looked for this far (fraction of the span) from the midpoint: all
# along the wing but its tips, so that something stronger off the middle (the real fuselage
# of a wing whose tip ran onto a ghost) shows as a large offset.
FUSELAGE_SEARCH_FRAC = 0.45


@dataclass(frozen=True, slots=True)
class FuselagePeak:
    """ratio: peak / (wing level + 2 noise) of the across-summed |diff| profile between two
    tips (0 when it cannot be taken); offset_frac: the peak's position from the tips'
    midpoint, as a fraction of the span (signed, + towards the second tip)."""

    ratio: float
    offset_frac: float


def fuselage_peak(
    diff: npt.NDArray[np.float32],
    origin_xy: tuple[int, int],
    tips_uv: FloatArray,
    noise_sigma: float,
) -> FuselagePeak:
    """How much, and where, the middle of a measured wing stands out from the wing itself.

    An aircraft's fuselage is several times thicker than its wing, so the contrast summed
    across the wing axis peaks between the tips (a large engine nacelle on the wing would
    have to be weaker than the fuselage), at their midpoint up to a few percent of
    the span (the fuselage is the wing's root; measured |offset| <= 0.033 on a straight
    approach and <= 0.074 in a 20 deg crab, on rendered approaches within 1.2 km). A cloud
    edge or a contrail is a uniform line (low ratio), and a tip that ran along a cloud edge
    beside the wing moves the midpoint away from the fuselage (large offset).
    """
    e = tips_uv[1] - tips_uv[0]
    span = float(np.hypot(e[0], e[1]))
    if not span >= 4.0:
        return FuselagePeak(0.0, 0.0)
    axis = e / span
    normal = np.array([-axis[1], axis[0]])
    half_t = max(3.0, 0.15 * span)
    s = np.arange(0.0, span + 1e-9, 0.5)
    t = np.arange(-half_t, half_t + 1e-9, 0.5)
    grid = tips_uv[0][None, None, :] + s[:, None, None] * axis + t[None, :, None] * normal
    samples = sample_grid(diff, origin_xy, grid)
    prof = np.abs(np.asarray(samples, dtype=np.float64)).sum(axis=1) * 0.5  # (n_s,)
    k = max(1, round(0.05 * span / 0.5))
    prof = np.convolve(prof, np.ones(k) / k, mode="same")
    x = s / span - 0.5
    middle = np.abs(x) <= FUSELAGE_SEARCH_FRAC
    wing = (np.abs(x) >= 0.25) & (np.abs(x) <= 0.4)
    if not (np.any(middle) and np.any(wing)):
        return FuselagePeak(0.0, 0.0)
    noise = noise_sigma * math.sqrt(len(t) * 0.5) * math.sqrt(0.5 / max(k * 0.5, 0.5))
    i = int(np.argmax(prof[middle]))
    ratio = float(prof[middle][i] / (median_small(prof[wing]) + 2.0 * noise))
    return FuselagePeak(ratio, float(x[middle][i]))
