"""`runway-tracker dme-sim`: paper C's simulation, Table 4, HDOP/VDOP, Fig. 9 and the EKF.

Writes into --out: table4.json ({"method1": {...}, "method2": {...}}, RMS north_m, east_m,
horizontal_m, vertical_m of the --seed run), stations.json, dop.csv, results.json (Monte
Carlo Table 4 over --runs seeds, EKF, flight-direction test, Fig. 9 cells) and PNG plots.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from service.dme.layouts import LAYOUTS
from service.dme.simulation import SimConfig, SimRun, run_simulation
from service.dme.study import (
    Direction,
    Fig9Cell,
    fig9_study,
    improvement,
    pooled_rms,
    run_many,
)
from service.errors import InputError

log = logging.getLogger(__name__)
COLUMNS = ("north_m", "east_m", "horizontal_m", "vertical_m")


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "dme-sim",
        help="paper C: multi-DME positioning with time-misaligned ranges (Table 4, Fig. 9)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--stations", type=int, default=5, help="stations used, 3..5 (default 5)")
    p.add_argument(
        "--layout", default="ring", help=f"station layout: {', '.join(LAYOUTS)} (default ring)"
    )
    p.add_argument("--seed", type=int, default=0, help="random seed of the Table 4 run")
    p.add_argument("--out", type=Path, default=Path("dme_out"), help="output folder")
    p.add_argument(
        "--runs",
        type=int,
        default=5,
        help="Monte-Carlo runs per Fig. 9 cell and for the pooled Table 4",
    )
    p.add_argument(
        "--velocity",
        default="sensor",
        help="velocity for projection/coasting: sensor (IRU, 0.5 m/s) or differenced fixes",
    )
    p.add_argument("--no-fig9", action="store_true", help="skip the Fig. 9 station study")
    p.set_defaults(func=run)


def _config(args: argparse.Namespace) -> SimConfig:
    if args.velocity not in ("sensor", "differenced"):
        raise InputError(f"--velocity must be 'sensor' or 'differenced', got {args.velocity!r}")
    cfg = SimConfig(
        layout=args.layout,
        n_stations=args.stations,
        seed=args.seed,
        velocity_source=args.velocity,
    )
    cfg.validate()
    return cfg


def _table(rows: list[tuple[str, dict[str, float]]]) -> str:
    head = f"{'':10s} {'North':>9s} {'East':>9s} {'Horiz.':>9s} {'Vert.':>9s}"
    lines = [head] + [f"{n:10s} " + " ".join(f"{r[c]:9.2f}" for c in COLUMNS) for n, r in rows]
    return "\n".join(lines)


def _fig9_text(cells: list[Fig9Cell]) -> str:
    lines = [
        f"{'layout':9s} {'N':>2s} {'m1 RMS':>8s} {'m2 RMS':>8s} {'m2 max':>8s} {'EKF':>7s} "
        f"{'HDOP':>5s} {'30xHDOP':>8s} {'ratio':>6s}"
    ]
    for c in cells:
        lines.append(
            f"{c.layout:9s} {c.n_stations:2d} {c.method1_horizontal_rms_m:8.1f} "
            f"{c.method2_horizontal_rms_m:8.1f} {c.method2_horizontal_max_m:8.1f} "
            f"{c.ekf_horizontal_rms_m:7.1f} {c.hdop_rms:5.2f} {c.predicted_m:8.1f} {c.ratio:6.2f}"
        )
    return "\n".join(lines)


def _plot_errors(sim: SimRun, out: Path) -> list[Path]:
    paths = [out / "dme_horizontal_error.png", out / "dme_error_scatter.png", out / "dme_dop.png"]
    fig, ax = plt.subplots(figsize=(9, 4.5))
    for name, m, style in (
        ("method 1 (no correction)", sim.method1, "tab:red"),
        ("method 2 (velocity projection)", sim.method2, "tab:blue"),
        ("EKF (each range at its time)", sim.ekf, "tab:green"),
    ):
        ax.plot(m.t_s, m.horizontal_m(), color=style, lw=1.0, label=name)
    for t in (100.0, 266.0):
        ax.axvline(t, color="0.6", ls=":", lw=1)
    ax.set_yscale("log")
    ax.set(
        xlabel="time since departure [s]",
        ylabel="horizontal error [m]",
        title=(
            f"Horizontal error, layout {sim.config.layout}, "
            f"{sim.config.n_stations} stations, seed {sim.config.seed}"
        ),
    )
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(paths[0], dpi=110)
    plt.close(fig)

    fig, axs = plt.subplots(1, 2, figsize=(9, 4.5))
    for ax, (name, m) in zip(
        axs, (("method 1", sim.method1), ("method 2", sim.method2)), strict=True
    ):
        ax.scatter(m.err_enu_m[:, 0], m.err_enu_m[:, 1], s=6, alpha=0.6)
        lim = float(np.max(np.abs(m.err_enu_m[:, :2]))) * 1.1
        ax.annotate(
            "",
            xy=(0.6 * lim * 0.63, 0.6 * lim * 0.78),
            xytext=(0, 0),
            arrowprops={"arrowstyle": "->", "color": "k"},
        )
        ax.text(0.05, 0.93, "arrow: flight direction (NE)", transform=ax.transAxes, fontsize=8)
        ax.set(
            xlim=(-lim, lim),
            ylim=(-lim, lim),
            xlabel="East error [m]",
            ylabel="North error [m]",
            title=f"{name}: horizontal error",
            aspect="equal",
        )
        ax.axhline(0, color="0.7", lw=0.8)
        ax.axvline(0, color="0.7", lw=0.8)
    fig.tight_layout()
    fig.savefig(paths[1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(9, 4))
    ax.plot(sim.t_dop_s, sim.hdop, label="HDOP (3-D solution)")
    ax.plot(sim.t_dop_s, sim.hdop_aided, "--", label="HDOP (altitude-aided)")
    ax.plot(sim.t_dop_s, sim.vdop, label="VDOP (3-D solution)")
    ax.set_yscale("log")
    ax.set(
        xlabel="time since departure [s]", ylabel="DOP", title="HDOP / VDOP along the trajectory"
    )
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(paths[2], dpi=110)
    plt.close(fig)
    return paths


def _plot_fig9(cells: list[Fig9Cell], out: Path) -> Path:
    path = out / "dme_fig9.png"
    layouts = list(dict.fromkeys(c.layout for c in cells))
    fig, ax = plt.subplots(figsize=(9, 4.5))
    x = np.arange(len(layouts))
    for k, (n, mark) in enumerate(((5, "o"), (4, "s"), (3, "*"))):
        ys = [
            next(c.method2_horizontal_rms_m for c in cells if c.layout == lay and c.n_stations == n)
            for lay in layouts
        ]
        pred = [
            next(c.predicted_m for c in cells if c.layout == lay and c.n_stations == n)
            for lay in layouts
        ]
        ax.plot(x + 0.08 * (k - 1), ys, mark + "-", label=f"{n} stations, method 2 RMS")
        ax.plot(x + 0.08 * (k - 1), pred, mark, mfc="none", color="0.4")
    ax.plot([], [], "o", mfc="none", color="0.4", label="eq. (12): 30 m x HDOP")
    ax.set_xticks(x, layouts)
    ax.set(ylabel="horizontal RMS error [m]", title="Fig. 9 study: station count and layout")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _report_seed_run(sim: SimRun, out: Path) -> dict[str, Any]:
    """Stations, Table 4 of the --seed run and the flight-direction test; writes JSON."""
    cfg = sim.config
    print(f"stations ({cfg.layout}, {cfg.n_stations}):")
    for s in sim.stations:
        print(f"  {s.name}: {s.lat_deg:.2f} N {s.lon_deg:.2f} E {s.height_m:.0f} m")
    stations = {"layout": cfg.layout, "stations": [asdict(s) for s in sim.stations]}
    (out / "stations.json").write_text(json.dumps(stations, indent=2))
    table4 = {"method1": sim.method1.rms(), "method2": sim.method2.rms()}
    (out / "table4.json").write_text(json.dumps(table4, indent=2))
    print(
        f"\nTable 4, RMS position error [m], seed {cfg.seed} "
        f"(1 s outputs, {sim.method2.t_s.size} epochs):"
    )
    rows = [("method 1", table4["method1"]), ("method 2", table4["method2"])]
    print(_table([*rows, ("EKF", sim.ekf.rms())]))
    gain = improvement(table4["method1"]["horizontal_m"], table4["method2"]["horizontal_m"])
    d1 = Direction.of(sim.method1)
    print(f"horizontal improvement of method 2 over method 1: {100 * gain:.1f} %")
    print(
        f"method 1 error along the flight direction: mean {d1.mean_along_m:.1f} m "
        f"(cross {d1.mean_cross_m:.1f} m), "
        f"behind the aircraft in {100 * d1.fraction_behind:.0f} % of epochs"
    )
    print(
        f"HDOP (3-D) {sim.hdop.min():.2f}..{sim.hdop.max():.2f}, "
        f"VDOP {sim.vdop.min():.1f}..{sim.vdop.max():.1f} (cruise {sim.vdop[180]:.1f})"
    )
    with (out / "dop.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t_s", "hdop", "vdop", "hdop_aided"])
        for row in zip(sim.t_dop_s, sim.hdop, sim.vdop, sim.hdop_aided, strict=True):
            w.writerow([f"{v:.6g}" for v in row])
    return {
        "config": {
            k: str(v) if not isinstance(v, int | float) else v for k, v in asdict(cfg).items()
        },
        "table4_seed": table4 | {"ekf": sim.ekf.rms()},
        "improvement_horizontal": gain,
        "method1_direction": asdict(d1),
        "method2_direction": asdict(Direction.of(sim.method2)),
    }


def _report_pooled(sim: SimRun, runs: int) -> dict[str, Any]:
    """Table 4 pooled over `runs` seeds starting at the --seed run."""
    cfg = sim.config
    sims = [sim, *run_many(replace(cfg, seed=cfg.seed + 1), runs - 1)] if runs > 1 else [sim]
    names = ("method1", "method2", "ekf")
    pooled = {name: pooled_rms([getattr(s, name) for s in sims]) for name in names}
    print(f"\nTable 4 pooled over {len(sims)} runs (seeds {cfg.seed}..{cfg.seed + len(sims) - 1}):")
    print(_table([(n.replace("method", "method "), pooled[n]) for n in names]))
    return {"table4_pooled": pooled, "runs": len(sims)}


def run(args: argparse.Namespace) -> int:
    cfg = _config(args)
    if args.runs < 1:
        raise InputError(f"--runs must be >= 1, got {args.runs}")
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    sim = run_simulation(cfg)
    results = _report_seed_run(sim, out)
    results |= _report_pooled(sim, args.runs)
    plots = _plot_errors(sim, out)
    if not args.no_fig9:
        cells = fig9_study(cfg, args.runs)
        print(f"\nFig. 9 study, method 2 horizontal error [m] over {args.runs} runs per cell:")
        print(_fig9_text(cells))
        results["fig9"] = [asdict(c) | {"ratio": c.ratio} for c in cells]
        plots.append(_plot_fig9(cells, out))
    (out / "results.json").write_text(json.dumps(results, indent=2))
    print(
        f"\nwrote {out / 'table4.json'}, stations.json, dop.csv, results.json, "
        + ", ".join(p.name for p in plots)
    )
    log.info("dme-sim done: %s", out)
    return 0
