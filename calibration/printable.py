"""Printable boards (PNG or PDF) whose squares have their exact size when printed at 100 %.

The page is drawn in millimetres: the board raster is placed with an exact extent, a scale
bar of known length is printed beside it so the user can check the print with a ruler, and
the PNG carries its DPI so image viewers and printers size it correctly.
"""

from __future__ import annotations

from pathlib import Path

from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from calibration.board import MM_PER_INCH, BoardSpec, render_board
from calibration.errors import CalibrationError

PAPER_MM: dict[str, tuple[float, float]] = {
    "A4": (210.0, 297.0),
    "A3": (297.0, 420.0),
    "A2": (420.0, 594.0),
    "A1": (594.0, 841.0),
    "A0": (841.0, 1189.0),
    "letter": (215.9, 279.4),
}
LABEL_MM = 14.0  # room under the board for the label and the scale bar


def page_size_mm(spec: BoardSpec, paper: str, margin_mm: float) -> tuple[float, float]:
    """Page (width, height) in mm: the named paper turned to fit, or 'fit' = board + margins."""
    bw, bh = spec.size_mm
    need_w, need_h = bw + 2 * margin_mm, bh + 2 * margin_mm + LABEL_MM
    if paper == "fit":
        return need_w, need_h
    if paper not in PAPER_MM:
        raise CalibrationError(
            f"unknown paper {paper!r}, expected one of {', '.join([*PAPER_MM, 'fit'])}"
        )
    pw, ph = PAPER_MM[paper]
    for w, h in ((pw, ph), (ph, pw)):
        if need_w <= w and need_h <= h:
            return w, h
    raise CalibrationError(
        f"board {spec} needs {need_w:.0f} x {need_h:.0f} mm with margins but {paper} is "
        f"{pw:.0f} x {ph:.0f} mm: use a larger --paper, --paper fit, or smaller squares"
    )


def write_printable_board(
    spec: BoardSpec, out: Path, paper: str = "fit", dpi: int = 300, margin_mm: float = 10.0
) -> tuple[float, float]:
    """Write a PNG or PDF (by suffix) of the board; returns the page size in mm."""
    suffix = out.suffix.lower()
    if suffix not in (".png", ".pdf"):
        raise CalibrationError(f"board output must end in .png or .pdf, got {out.name!r}")
    if not 72 <= dpi <= 1200:
        raise CalibrationError(f"--dpi must be in [72, 1200], got {dpi}")
    if margin_mm < spec.square_mm * 0.5 and spec.kind == "checkerboard":
        # The checkerboard detector needs a white quiet zone around the outer squares.
        margin_mm = spec.square_mm * 0.5
    page_w, page_h = page_size_mm(spec, paper, margin_mm)
    bw, bh = spec.size_mm
    x0 = (page_w - bw) / 2.0
    y0 = (page_h - bh + LABEL_MM) / 2.0  # from the bottom, in mm
    px_per_mm = max(dpi / MM_PER_INCH, 4.0)
    image = render_board(spec, px_per_mm, margin_mm=0.0)

    fig = Figure(figsize=(page_w / MM_PER_INCH, page_h / MM_PER_INCH), dpi=dpi)
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.set_xlim(0.0, page_w)
    ax.set_ylim(0.0, page_h)
    ax.set_axis_off()
    ax.imshow(
        image,
        cmap="gray",
        vmin=0,
        vmax=255,
        extent=(x0, x0 + bw, y0, y0 + bh),
        interpolation="nearest",
        origin="upper",
    )
    bar_mm = 100.0 if bw >= 120.0 else 50.0 if bw >= 60.0 else 20.0
    bar_y = y0 - 8.0
    ax.add_patch(Rectangle((x0, bar_y), bar_mm, 1.5, color="black", linewidth=0))
    ax.text(x0 + bar_mm + 2.0, bar_y, f"{bar_mm:g} mm", fontsize=7, va="bottom")
    label = (
        f"{spec}   square {spec.square_mm:g} mm"
        + (f", marker {spec.marker_mm:g} mm" if spec.kind == "charuco" else "")
        + "   print at 100 % (no 'fit to page') and check the bar with a ruler"
    )
    ax.text(x0, bar_y - 4.0, label, fontsize=6, va="bottom")
    fig.savefig(str(out), dpi=dpi, format=suffix[1:])
    return page_w, page_h
