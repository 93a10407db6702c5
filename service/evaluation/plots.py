"""PNG plots of a track against truth (matplotlib Figure objects rendered by the Agg canvas:
no pyplot, no global backend state, no display needed).

range_time.png   measured vs true range over time
range_error.png  range error and % error vs true range (paper B Figs. 11-13)
axes_time.png    x, y, z measured vs true over time (paper B Figs. 17-19)
plan_profile.png plan (x right vs z forward) and profile (height -y vs z forward)
"""

from __future__ import annotations

from pathlib import Path

from matplotlib.figure import Figure

from service.evaluation.tables import Matched

PLOT_FILES = ("range_time.png", "range_error.png", "axes_time.png", "plan_profile.png")


def write_plots(m: Matched, out: Path, title: str) -> list[Path]:
    det = m.detected & m.visible
    t = m.t_s
    paths: list[Path] = []

    fig = _fig((8, 4.5))
    ax = fig.subplots()
    ax.plot(t, m.range_true_m, "k-", lw=1.2, label="truth")
    ax.plot(t[det], m.range_track_m[det], ".", ms=2, color="tab:red", label="camera track")
    ax.set(xlabel="image time (s)", ylabel="range (m)", title=f"{title}: range")
    ax.legend()
    ax.grid(alpha=0.3)
    paths.append(_save(fig, out / "range_time.png"))

    fig = _fig((8, 6.5))
    a1, a2 = fig.subplots(2, 1, sharex=True)
    err = m.range_track_m[det] - m.range_true_m[det]
    a1.plot(m.range_true_m[det], err, ".", ms=2, color="tab:blue")
    a1.axhline(0, color="k", lw=0.8)
    a1.set(ylabel="range error (m)", title=f"{title}: range error vs range")
    a2.plot(m.range_true_m[det], 100 * err / m.range_true_m[det], ".", ms=2, color="tab:green")
    a2.axhline(0, color="k", lw=0.8)
    a2.set(xlabel="true range (m)", ylabel="range error (% of range)")
    for a in (a1, a2):
        a.grid(alpha=0.3)
    paths.append(_save(fig, out / "range_error.png"))

    fig = _fig((8, 8))
    axes = fig.subplots(3, 1, sharex=True)
    for k, (a, name) in enumerate(zip(axes, ("x right", "y down", "z forward"), strict=True)):
        a.plot(t, m.pos_true_m[:, k], "k-", lw=1.2, label="truth")
        a.plot(t[det], m.pos_track_m[det, k], ".", ms=2, color="tab:red", label="camera track")
        a.set(ylabel=f"{name} (m)")
        a.grid(alpha=0.3)
    axes[0].set_title(f"{title}: position in the camera frame")
    axes[0].legend()
    axes[-1].set_xlabel("image time (s)")
    paths.append(_save(fig, out / "axes_time.png"))

    fig = _fig((8, 7))
    a1, a2 = fig.subplots(2, 1)
    a1.plot(m.pos_true_m[:, 2], m.pos_true_m[:, 0], "k-", lw=1.2, label="truth")
    a1.plot(m.pos_track_m[det, 2], m.pos_track_m[det, 0], ".", ms=2, color="tab:red",
            label="camera track")  # fmt: skip
    a1.set(xlabel="z forward (m)", ylabel="x right (m)", title=f"{title}: plan")
    a1.legend()
    a2.plot(m.pos_true_m[:, 2], -m.pos_true_m[:, 1], "k-", lw=1.2)
    a2.plot(m.pos_track_m[det, 2], -m.pos_track_m[det, 1], ".", ms=2, color="tab:red")
    a2.set(xlabel="z forward (m)", ylabel="up, -y (m)", title="profile")
    for a in (a1, a2):
        a.grid(alpha=0.3)
    paths.append(_save(fig, out / "plan_profile.png"))
    return paths


def _save(fig: Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def _fig(size_in: tuple[float, float]) -> Figure:
    return Figure(figsize=size_in)
