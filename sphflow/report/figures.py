"""Shared figure plumbing: the Agg backend, one look for every flow class, PNG + SVG output.

Every report figure is written twice, PNG (embedded in report.html) and SVG (for papers),
under the same stem, so a figure can always be regenerated or restyled from the same data.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: the report never opens a window
import matplotlib.pyplot as plt  # noqa: E402

#: Marker shape AND colour per flow class, so the classes stay apart in grey-scale print and
#: for colour-blind readers (Okabe-Ito palette).
CLASS_STYLE = {
    "no_turning": {"marker": "o", "color": "#0072B2", "label": "no turning"},
    "helical": {"marker": "^", "color": "#D55E00", "label": "helical"},
    "choking": {"marker": "s", "color": "#CC79A7", "label": "choking"},
    "unstable": {"marker": "X", "color": "#000000", "label": "unstable (failed numerically)"},
    "inconclusive": {"marker": "D", "color": "#777777", "label": "inconclusive (never steady, hollow)"},
    "no result": {"marker": "d", "color": "#999999", "label": "no result (run missing or incomplete)"},
}

MEASURED_BETA_DEG = 22.5
"""Angle from the bend start of the section where the positive standing wave reached the pipe
invert in the calibration experiment (the reference paper's beta, its sec. 4 and Fig. 7:
Q = 22.4 l/s, h0 = 0.09 m, D = 0.15 m); compare with a run's ``beta_invert``."""

CALIBRATION_CASE = {"h0_over_D": 0.6, "froude": 0.0224 / (9.81 * 0.15 * 0.09**4) ** 0.5}
"""The reference paper's calibration case: h0/D = 0.09/0.15 = 0.6 and Fr0 = Q/sqrt(g D h0^4) = 2.28."""

REFERENCE_PAPER = ("Rosić, Kolarević, Savić, Đorđević, Kapor, \"Numerical modelling of supercritical flow in "
                   "circular conduit bends using SPH method\", Journal of Hydrodynamics, "
                   "doi:10.1016/S1001-6058(16)60744-8")
"""The paper this package reproduces, cited in full wherever a reader meets it first."""

EXPERIMENT = {"h0_over_D": CALIBRATION_CASE["h0_over_D"], "froude": CALIBRATION_CASE["froude"],
              "discharge": 0.0224, "h0": 0.09, "D": 0.15, "R": 0.45, "Theta_deg": 45.0,
              "flow_class": "helical", "beta_deg": MEASURED_BETA_DEG}
"""The measurement the reference paper calibrates against (its sec. 4, Fig. 7): Q = 22.4 l/s,
h0 = 0.09 m in a D = 0.15 m pipe with R/D = 3 and a 45 deg bend; helical flow, beta = 22.5 deg."""


@dataclass(frozen=True)
class SavedFigure:
    """Where a figure went and what it shows."""

    stem: str
    png: Path
    svg: Path
    caption: str

    @property
    def files(self) -> list[Path]:
        """[png, svg]: what a command lists as written."""
        return [self.png, self.svg]


def new_figure(width: float = 6.4, height: float = 4.4, **kwargs):
    """A figure with constrained layout, so legends and labels never get cut off."""
    return plt.subplots(figsize=(width, height), layout="constrained", **kwargs)


def save_figure(fig, folder: Path, stem: str, caption: str) -> SavedFigure:
    """Write ``stem.png`` (150 dpi) and ``stem.svg`` into ``folder`` and close the figure."""
    folder.mkdir(parents=True, exist_ok=True)
    png, svg = folder / f"{stem}.png", folder / f"{stem}.svg"
    fig.savefig(png, dpi=150)
    # The layout is now solved; keep it for the SVG instead of solving it again (a third of the
    # cost of a multi-panel figure). Sizes are in points, so the same layout fits both formats.
    fig.set_layout_engine("none")
    fig.savefig(svg)
    plt.close(fig)
    return SavedFigure(stem=stem, png=png, svg=svg, caption=caption)


def slug(text: str) -> str:
    """A file-name-safe stem from a study name."""
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in str(text)).strip("_") or "study"


def is_calibration_case(h0_over_D, froude, rtol: float = 0.02) -> bool:
    """Whether (h0/D, Fr0) is the reference paper's calibration case, where beta = 22.5 deg was measured."""
    try:
        h, f = float(h0_over_D), float(froude)
    except (TypeError, ValueError):
        return False
    return (abs(h - CALIBRATION_CASE["h0_over_D"]) <= rtol * CALIBRATION_CASE["h0_over_D"]
            and abs(f - CALIBRATION_CASE["froude"]) <= rtol * CALIBRATION_CASE["froude"])


__all__ = ["CLASS_STYLE", "MEASURED_BETA_DEG", "CALIBRATION_CASE", "REFERENCE_PAPER", "EXPERIMENT", "SavedFigure",
           "new_figure", "save_figure", "is_calibration_case", "slug", "plt"]
