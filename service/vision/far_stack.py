"""A short temporal stack of a far aircraft's difference image, aligned on its fuselage
(paper B section 2.1, far range; an experiment measured by bench/bench_far_stack.py).

Far away the wing is a line of a few grey levels in sensor noise, compression blocks and
cloud texture. The aircraft's image changes little over half a second (the span by ~1 % on
approach), while the noise is new in every frame and the clouds drift past it: the mean of
the last frames' difference images, each resampled about its own fuselage centre and scaled
to the newest frame's span, keeps the wing and lowers the noise by sqrt(N).

`stack_aligned` builds that mean on a (2 half_h + 1, 2 half_w + 1) grid of the newest
frame's pixels centred on its fuselage (the grid's centre pixel is the fuselage centre); a
line measurement (service.vision.line_tips) then runs on the stack as on one frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from service.vision.background import F32Array
from service.vision.sampling import sample_grid

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class StackFrame:
    """One frame for the stack: diff (h, w) signed difference of the window at origin_xy,
    centre_uv (2,) its fuselage centre (frame pixels), span_px the span predicted for it."""

    diff: F32Array
    origin_xy: tuple[int, int]
    centre_uv: FloatArray
    span_px: float


def stack_aligned(frames: Sequence[StackFrame], half_w: int, half_h: int) -> F32Array | None:
    """The mean of the frames' differences on the newest frame's grid (see the module).

    Offset (dx, dy) from the newest fuselage centre reads each frame k at
    centre_k + (dx, dy) * span_k / span_newest. None without frames or for an unusable
    span."""
    if not frames or half_w < 1 or half_h < 1:
        return None
    ref = frames[-1].span_px
    if not (np.isfinite(ref) and ref > 0):
        return None
    dy, dx = np.mgrid[-half_h : half_h + 1, -half_w : half_w + 1].astype(np.float64)
    off = np.stack([dx, dy], axis=-1)  # (2 half_h + 1, 2 half_w + 1, 2)
    acc = np.zeros(dx.shape, np.float64)
    n = 0
    for fr in frames:
        if not (np.isfinite(fr.span_px) and fr.span_px > 0):
            continue
        c = np.asarray(fr.centre_uv, dtype=np.float64)
        if not np.all(np.isfinite(c)):
            continue
        grid = c[None, None, :] + off * (fr.span_px / ref)
        acc += sample_grid(fr.diff, fr.origin_xy, grid).astype(np.float64)
        n += 1
    if n == 0:
        return None
    return np.asarray(acc / n, dtype=np.float32)
