"""Surface profiles along the bend (the reference paper's Fig. 8): inner- and outer-wall mean
elevation vs theta.

The profile is read from the run file's steady-window mean ``mean_surface_elevation``
(section, side) on the sections whose ``section_kind`` is ``bend``, ordered by ``theta``.
A measured reference profile is drawn when the run file's ``reference_profile`` attribute
names a CSV with columns ``theta_deg,z_m`` (a relative path is taken relative to the run
file's folder, then to the study folder).
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr

from ..diagnostics import loss
from ..diagnostics.wave_angle import SHARE
from .figures import SavedFigure, new_figure, save_figure


MAX_COLUMNS = 3
PANEL_WIDTH_IN = 3.5
"""Three panels of 3.5 in: 10.5 in, which report.html shows at 1008 CSS px, inside its page."""


def bend_profile(ds: xr.Dataset, side: str = "inner",
                 variable: str = "mean_surface_elevation") -> tuple[np.ndarray, np.ndarray]:
    """(theta [degree], z [m]) of the steady mean surface elevation (or another (section, side)
    ``variable``) on one wall of the bend.

    Sections outside the bend (``section_kind`` other than ``bend`` or NaN theta) are left
    out; dry sections stay NaN. Empty arrays when the run file has no mean profile.
    """
    if variable not in ds or "theta" not in ds:
        return np.array([]), np.array([])
    theta = np.asarray(ds["theta"].values, dtype=float)
    kind = np.asarray(ds["section_kind"].values).astype(str) if "section_kind" in ds.variables else \
        np.where(np.isfinite(theta), "bend", "other")
    z = np.asarray(ds[variable].sel(side=side).values, dtype=float)
    keep = (kind == "bend") & np.isfinite(theta)
    order = np.argsort(theta[keep], kind="stable")
    return theta[keep][order], z[keep][order]


def reference_profile_path(ds: xr.Dataset, run_path: str | Path, study_folder: Path) -> Path | None:
    """The CSV named by the ``reference_profile`` attribute, resolved; None when absent."""
    name = str(ds.attrs.get("reference_profile", "") or "").strip()
    if not name:
        return None
    candidate = Path(name)
    if candidate.is_absolute():
        return candidate
    for base in (Path(run_path).parent, study_folder):
        if (base / candidate).exists():
            return base / candidate
    return Path(run_path).parent / candidate


def read_reference_profile(path: Path) -> tuple[np.ndarray, np.ndarray] | str:
    """(theta [degree], z [m]) from a ``theta_deg,z_m`` CSV, or a string saying what is wrong.

    The file is read by the runner's reader (:func:`sphflow.diagnostics.loss.read_reference_profile`);
    the report draws and scores bend profiles, so an ``s_m,z_m`` file is reported, not used.
    """
    try:
        axis, positions, z = loss.read_reference_profile(path)
    except (ValueError, OSError, pd.errors.ParserError, pd.errors.EmptyDataError) as err:
        return str(err)
    if axis != "theta_deg":
        return f"reference profile {path} is given along s_m; the report compares bend profiles by theta_deg"
    order = np.argsort(positions, kind="stable")
    return positions[order], z[order]


def plot_profile(ax, ds: xr.Dataset, title: str, reference=None, diameter: float = math.nan,
                 beta: float = math.nan, beta_crown: float = math.nan, crown_share=None) -> bool:
    """Draw one run's inner and outer wall profiles on ``ax``; False when there is nothing to draw.

    ``reference`` is an optional (theta, z) pair drawn as a line (the reference paper's style:
    measured inner-wall profile as a line, SPH as markers). The pipe crown (z = D) and the
    run's β_invert and β_crown are marked when known. ``crown_share`` (theta, share of the
    averaging window, and optionally what the share is of: "outer wall at the crown" or
    "crown wetted"), given for a helical run, is drawn as grey bars on a right-hand axis in the
    panel's upper part with the rule's 50% dotted, so that the panel shows why it is helical.
    The title is wrapped to the panel's width.
    """
    theta_in, z_in = bend_profile(ds, "inner")
    theta_out, z_out = bend_profile(ds, "outer")
    drawn = False
    if np.isfinite(z_in).any():
        ax.plot(theta_in, z_in, "o", ms=4, color="#0072B2", label="SPH inner wall")
        drawn = True
    if np.isfinite(z_out).any():
        ax.plot(theta_out, z_out, "^", ms=4, color="#D55E00", label="SPH outer wall")
        drawn = True
    if reference is not None:
        ax.plot(reference[0], reference[1], "-", color="#333333", lw=1.5, label="measured inner wall")
    if math.isfinite(diameter):
        ax.axhline(diameter, color="#777777", lw=0.8, ls="--", label="pipe crown (z = D)")
    if math.isfinite(beta):
        ax.axvline(beta, color="#009E73", lw=1.2, ls=":", label=f"β_invert = {beta:.1f}°")
    if math.isfinite(beta_crown):
        ax.axvline(beta_crown, color="#56B4E9", lw=1.0, ls="-.", label=f"β_crown = {beta_crown:.1f}°")
    if crown_share is not None and len(crown_share[0]):
        theta, share = crown_share[:2]
        what = crown_share[2] if len(crown_share) > 2 else "crown wetted"
        twin = ax.twinx()
        step = float(np.median(np.diff(np.sort(theta)))) if len(theta) > 1 else 2.5
        twin.bar(theta, 100 * np.asarray(share), width=0.8 * step, color="#999999", alpha=0.35, zorder=0,
                 label=f"{what} [% of the steady window]")
        twin.axhline(100 * SHARE, color="#999999", lw=0.7, ls=":", zorder=0)
        twin.set_ylim(-300, 100)  # the bars fill the top quarter of the panel, above the profiles' bulk
        twin.set_yticks([0, 100], ["0", "100%"])
        twin.tick_params(axis="y", labelsize=6, colors="#777777", length=2, pad=1)
        ax.set_zorder(twin.get_zorder() + 1)  # profiles above the bars
        ax.patch.set_visible(False)
        ax._crown_twin = twin  # noqa: SLF001 - for profile_figure's legend
    if not drawn:
        ax.text(0.5, 0.5, "no steady mean profile\n(no steady window found)", ha="center", va="center",
                transform=ax.transAxes, color="#777777")
    ax.set_title(_wrap(title, ax), fontsize=8)
    ax.set_xlabel("θ from bend start [°]")
    ax.set_ylabel("z above invert [m]")
    ax.grid(alpha=0.3)
    return drawn


def _wrap(title: str, ax, fontsize: float = 8.0) -> str:
    """Each line of ``title`` wrapped at the panel's width (about 0.55 em per character), never
    inside a "name = value" pair."""
    width_pt = ax.get_position().width * ax.figure.get_figwidth() * 72.0
    chars = max(12, int(width_pt / (0.55 * fontsize)))
    keep = "\u00a0=\u00a0"  # no-break spaces: textwrap does not split there, matplotlib draws spaces
    return "\n".join(textwrap.fill(line.replace(" = ", keep), chars) for line in title.split("\n"))


def profile_figure(runs: list[dict], folder: Path, stem: str, caption: str, title: str = "") -> SavedFigure:
    """One panel per run, in the layout of the reference paper's Fig. 8(b)-(i) (at most
    :data:`MAX_COLUMNS` columns, so that the figure fits report.html at its own size), in the
    order given.

    ``runs`` are dicts with keys ``ds``, ``title`` and optionally ``reference``, ``D``, ``beta``,
    ``beta_crown``, ``crown_share``; ``title`` goes above all panels (e.g. the case they share),
    wrapped to the figure's width.
    """
    n = max(len(runs), 1)
    cols = min(MAX_COLUMNS, n)
    rows = math.ceil(n / cols)
    fig, axes = new_figure(PANEL_WIDTH_IN * cols, 3.1 * rows + 0.6, nrows=rows, ncols=cols, squeeze=False,
                           sharey=True)
    for ax, run in zip(axes.flat, runs):
        plot_profile(ax, run["ds"], run["title"], run.get("reference"), run.get("D", math.nan),
                     run.get("beta", math.nan), run.get("beta_crown", math.nan), run.get("crown_share"))
    for ax in list(axes.flat)[len(runs):]:
        ax.set_visible(False)
    for k, ax in enumerate(axes.flat):  # label the outer panels only: x where no panel sits below
        if k + cols < len(runs):
            ax.set_xlabel("")
        if k % cols:
            ax.set_ylabel("")
    if title:
        fig.suptitle(textwrap.fill(title, max(40, int(PANEL_WIDTH_IN * cols * 72 / (0.55 * 10)))), fontsize=10)
    handles, labels = {}, []
    for ax in axes.flat:
        pairs = list(zip(*ax.get_legend_handles_labels()))
        twin = getattr(ax, "_crown_twin", None)
        if twin is not None:
            pairs += list(zip(*twin.get_legend_handles_labels()))
        for h, lab in pairs:
            key = lab.split(" = ")[0]
            if key not in handles:
                handles[key] = h
                labels.append({"β_invert": "β_invert (wave reaches the invert)",
                               "β_crown": "β_crown (wave reaches the crown)"}.get(key, lab))
    fig.legend(list(handles.values()), labels, loc="outside lower center", ncols=min(len(labels), cols + 1),
               fontsize=8)  # as many legend columns as the figure's width holds
    return save_figure(fig, folder, stem, caption)


__all__ = ["bend_profile", "reference_profile_path", "read_reference_profile", "plot_profile",
           "profile_figure"]
