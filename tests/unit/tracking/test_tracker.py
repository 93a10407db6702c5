"""Track stage: valid only after consistent fixes, invalid at once when the target is lost."""

from collections.abc import Sequence

import numpy as np

from service.tracking.output import CameraFix, TrackStatus
from service.tracking.tracker import CvTracker, TrackState, protection_level_m


def _fix(t: float, pos: np.ndarray, sigma: float = 2.0) -> CameraFix:
    return CameraFix(t, pos.astype(float), np.eye(3) * sigma**2, float(np.linalg.norm(pos)), sigma)


def _run(
    tracker: CvTracker, fixes: Sequence[CameraFix | None], dt: float = 1 / 30
) -> list[TrackState | None]:
    track: TrackState | None = None
    out: list[TrackState | None] = []
    for i, f in enumerate(fixes):
        track = tracker.advance(track, f, i * dt)
        out.append(track)
    return out


def test_confirms_after_consecutive_fixes() -> None:
    tr = CvTracker(confirm_hits=4)
    pos = np.array([0.0, 0.0, 500.0])
    fixes = [_fix(i / 30, pos + np.array([0, 0, -1.0]) * i) for i in range(6)]
    states = _run(tr, fixes)
    assert [s.status for s in states if s] == [TrackStatus.TENTATIVE] * 3 + [
        TrackStatus.CONFIRMED
    ] * 3


def test_coasts_invalid_then_lost() -> None:
    tr = CvTracker(confirm_hits=2, max_coast_s=0.2)
    pos = np.array([0.0, 0.0, 500.0])
    fixes: list[CameraFix | None] = [_fix(i / 30, pos) for i in range(5)] + [None] * 10
    states = _run(tr, fixes)
    assert states[4] is not None and states[4].status == TrackStatus.CONFIRMED
    assert states[5] is not None and states[5].status == TrackStatus.COASTING
    assert states[-1] is None


def test_reacquires_confirmed_after_short_coast() -> None:
    tr = CvTracker(confirm_hits=3, max_coast_s=1.0)
    pos = np.array([0.0, 0.0, 500.0])
    fixes: list[CameraFix | None] = [_fix(i / 30, pos) for i in range(5)]
    fixes += [None, None, _fix(7 / 30, pos)]
    states = _run(tr, fixes)
    assert states[6] is not None and states[6].status == TrackStatus.COASTING
    assert states[7] is not None and states[7].status == TrackStatus.CONFIRMED


def test_outlier_rejected_then_restart_on_persistent_new_target() -> None:
    tr = CvTracker(confirm_hits=3, max_rejects=3)
    a = np.array([0.0, 0.0, 500.0])
    b = np.array([80.0, 0.0, 900.0])
    fixes = [_fix(i / 30, a) for i in range(6)] + [_fix((6 + i) / 30, b) for i in range(4)]
    states = _run(tr, fixes)
    assert states[6] is not None and states[6].status == TrackStatus.COASTING
    np.testing.assert_allclose(states[6].x[:3], a, atol=1.0)
    last = states[-1]
    assert last is not None
    assert np.linalg.norm(last.x[:3] - b) < 5.0


def test_protection_level_from_largest_axis() -> None:
    cov = np.diag([1.0, 4.0, 100.0])
    assert protection_level_m(cov) > 10.0 * 5.0
