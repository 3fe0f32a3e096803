"""The Koshizuka & Oka (1996) dam break: ``sphflow check dam_break`` and tests/test_dam_break.py.

A water column collapses on a dry floor; the surge front is compared with DualSPHysics 5.0 at
the same spacing (a peer solution of the same model, asserted by the tests) and with the
measurement (reported: both codes lead it). :func:`run_dam_break` returns the comparison as
plain data, :func:`check` writes it (CSV, resolved config, a picture) and prints it.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..api import build_simulation
from ..config import FluidConfig, NumericsConfig, RunConfig, TimeConfig, to_dict
from ..data import reference_file
from ..memory import MemoryRefusal, available_memory, check_memory
from ..report.figures import new_figure, save_figure
from ..scenes import DamBreak2D
from ..sph.state import FLUID

#: Koshizuka & Oka (1996) surge-front measurements (shipped in sphflow/data/reference/).
KOSHIZUKA_OKA_CSV = "dam_break_koshizuka_oka_1996.csv"
#: The same column computed with DualSPHysics 5.0 at L/20, L/40 and L/80 (sphflow/data/reference/;
#: its header gives every setting). A peer solution of the same model, not a measurement.
DUALSPHYSICS_CSV = "dam_break_dualsphysics5_ko1996.csv"
#: The T range over which sphflow's front is compared with DualSPHysics's. Below T = 0.3 the front
#: has moved less than 0.06 L (about one dp at L/20), so the ratio says little; after T = 3 the fronts
#: reach the tank's end wall (Z = 4).
PEER_T_RANGE = (0.3, 3.0)
#: The measured time at which the check reports the lead over the experiment (the last one
#: before the computed fronts reach the tank's end wall).
LEAD_T = 2.719
#: How close sphflow's front must stay to DualSPHysics's in PEER_T_RANGE (asserted by
#: tests/test_dam_break.py, which says why 3%; drawn in the check's picture).
PEER_TOLERANCE = 0.03


def koshizuka_oka_front() -> pd.DataFrame:
    """Measured surge front: columns T (= t sqrt(2g/L)) and Z (= x_front / L)."""
    return pd.read_csv(reference_file(KOSHIZUKA_OKA_CSV), comment="#")


def dualsphysics_front() -> dict[int, pd.DataFrame]:
    """DualSPHysics 5.0's surge front per spacing: {divisions: DataFrame with T and Z}, for
    dp = L / divisions (20, 40 and 80)."""
    table = pd.read_csv(reference_file(DUALSPHYSICS_CSV), comment="#")
    fronts = {}
    for column in table.columns:
        if column.startswith("Z_L"):
            fronts[int(column[3:])] = pd.DataFrame({"T": table["T"], "Z": table[column]})
    return fronts


@dataclass
class DamBreakResult:
    config: RunConfig
    history: pd.DataFrame  # T, Z, t_s, x_front_m
    comparison: pd.DataFrame  # T, Z_measured, Z_sph, relative_error
    particles: int
    steps: int
    wall_seconds: float

    def max_relative_error(self, t_max: float) -> float:
        """Largest |error| against the measurement for T <= t_max."""
        c = self.comparison
        return float(np.abs(c.relative_error[c["T"] <= t_max]).max())

    @property
    def divisions(self) -> int:
        """d for dp = L / d."""
        return round(self.config.scene.column_width / self.config.numerics.dp)

    def error_at(self, t: float = LEAD_T) -> float:
        """(Z_sph - Z_measured) / Z_measured at the measured time t (the lead when positive)."""
        c = self.comparison
        row = c[np.isclose(c["T"], t)]
        return float(row["relative_error"].iloc[0]) if len(row) else math.nan


def peer_comparison(result: DamBreakResult) -> pd.DataFrame | None:
    """sphflow's front against DualSPHysics's at the same spacing, on the peer's times in
    PEER_T_RANGE: T, Z_peer, Z_sph and relative_error = (Z_sph - Z_peer) / Z_peer. None when
    the peer has no run at this spacing (it has L/20, L/40 and L/80)."""
    peer = dualsphysics_front().get(result.divisions)
    if peer is None or not math.isclose(result.config.scene.column_width / result.divisions,
                                        result.config.numerics.dp, rel_tol=1e-9):
        return None
    lo, hi = PEER_T_RANGE
    peer = peer[(peer["T"] >= lo) & (peer["T"] <= min(hi, result.history["T"].iloc[-1]))]
    z_sph = np.interp(peer["T"], result.history["T"], result.history["Z"])
    return pd.DataFrame({"T": peer["T"].to_numpy(), "Z_peer": peer["Z"].to_numpy(), "Z_sph": z_sph,
                         "relative_error": (z_sph - peer["Z"].to_numpy()) / peer["Z"].to_numpy()})


def dam_break_summary(results: list[DamBreakResult]) -> pd.DataFrame:
    """One row per spacing (coarse to fine): the largest |error| against DualSPHysics in
    PEER_T_RANGE and when it occurs (NaN where the peer has no run at that spacing), and the
    errors against Koshizuka & Oka's measurement (reported, not asserted: both codes lead it)."""
    rows = []
    for r in _coarse_to_fine(results):
        peer = peer_comparison(r)
        worst = None if peer is None else int(np.argmax(np.abs(peer["relative_error"].to_numpy())))
        rows.append({
            "spacing": _spacing_label(r), "dp_m": r.config.numerics.dp, "alpha": r.config.numerics.alpha,
            "particles": r.particles, "steps": r.steps, "wall_s": r.wall_seconds,
            "peer_max_abs_error": math.nan if peer is None else float(abs(peer["relative_error"].iloc[worst])),
            "peer_error_at_max": math.nan if peer is None else float(peer["relative_error"].iloc[worst]),
            "peer_T_at_max": math.nan if peer is None else float(peer["T"].iloc[worst]),
            f"experiment_error_T{LEAD_T}": r.error_at(LEAD_T),
            "experiment_max_abs_error_T<=2": r.max_relative_error(2.0),
            "experiment_max_abs_error_T<=3": r.max_relative_error(3.0),
        })
    return pd.DataFrame(rows)


def run_dam_break(divisions: int = 20, alpha: float = 0.1, t_max: float = 3.1) -> DamBreakResult:
    """Koshizuka & Oka dam break with dp = L / divisions, sampled every 0.05 in T.

    Set up as the DualSPHysics peer run (sphflow/data/reference/dam_break_dualsphysics5_ko1996.csv) as
    far as sphflow has the options: cubic spline with h = dp, c0 = 30 m/s, gamma = 7, CFL 0.3,
    Monaghan artificial viscosity alpha (0.1 there) on fluid-fluid and fluid-wall pairs, no
    density diffusion or shifting, and no Shepard filter (DualSPHysics 5 has none; sphflow's
    default filters every 35 steps, so it is switched off here). What sphflow cannot match: its
    time integration is the reference paper's predictor-corrector (the peer's is symplectic), and its walls
    are two layers of particles on a cell-centred lattice (scenes.base.wall_layers; the peer has
    one layer of dynamic boundary particles from GenCase's boxfill).

    The surge front is the largest x of any fluid particle plus dp/2 (the particle's extent),
    so that the initial front sits exactly at x = L.
    """
    scene = DamBreak2D()
    L = scene.column_width
    fluid = FluidConfig()
    scale = math.sqrt(2.0 * fluid.gravity / L)
    config = RunConfig(scene=scene, fluid=fluid,
                       numerics=NumericsConfig(dp=L / divisions, alpha=alpha, shepard_every=0),
                       time=TimeConfig(t_end=t_max / scale, output_interval=0.05 / scale))
    sim, _ = build_simulation(config)
    dp = config.numerics.dp
    rows = []

    def sample(s):
        st = s.state
        fluid_x = st.x[: st.n_active][st.kind[: st.n_active] == FLUID]
        x_front = float(fluid_x.max()) + 0.5 * dp
        rows.append((s.time * scale, x_front / L, s.time, x_front))

    t0 = time.perf_counter()
    sim.run(config.time.t_end, sample=sample, sample_interval=config.time.output_interval)
    wall = time.perf_counter() - t0
    history = pd.DataFrame(rows, columns=["T", "Z", "t_s", "x_front_m"])
    ref = koshizuka_oka_front()
    ref = ref[ref["T"] <= history["T"].iloc[-1]]
    z_sph = np.interp(ref["T"], history["T"], history["Z"])
    comparison = pd.DataFrame({"T": ref["T"], "Z_measured": ref["Z"], "Z_sph": z_sph,
                               "relative_error": (z_sph - ref["Z"]) / ref["Z"]})
    return DamBreakResult(config, history, comparison, sim.state.n_total, sim.steps, wall)


def _plot_fronts(results: list[DamBreakResult], title: str):
    """Two panels: every spacing's front beside DualSPHysics's at that spacing and the
    measurement; below, sphflow's error against the peer with the tolerance the tests assert."""
    fig, (ax, ax_err) = new_figure(6.4, 6.4, nrows=2, sharex=True, height_ratios=(2.2, 1))
    ref = koshizuka_oka_front()
    peers = dualsphysics_front()
    lo, hi = PEER_T_RANGE
    ax_err.fill_between([lo, hi], -100 * PEER_TOLERANCE, 100 * PEER_TOLERANCE, color="0.9",
                        label=f"test tolerance +-{PEER_TOLERANCE:.0%}, {lo:g} <= T <= {hi:g}")
    ax_err.axhline(0.0, color="0.5", lw=0.8)
    for k, r in enumerate(_coarse_to_fine(results)):
        colour, label = f"C{k}", _spacing_label(r)
        ax.plot(r.history["T"], r.history["Z"], "-", color=colour, label=f"sphflow, dp = {label}")
        peer = peers.get(r.divisions)
        comparison = peer_comparison(r)
        if peer is not None and comparison is not None:
            ax.plot(peer["T"], peer["Z"], "--", color=colour, lw=1.2, label=f"DualSPHysics 5.0, dp = {label}")
            ax_err.plot(comparison["T"], 100 * comparison["relative_error"], "-", color=colour, label=label)
    ax.plot(ref["T"], ref["Z"], "ko", label="Koshizuka & Oka (1996), experiment")
    ax.set_ylabel(r"$Z = x_\mathrm{front}/L$")
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax_err.set_xlabel(r"$T = t\sqrt{2g/L}$")
    ax_err.set_ylabel("sphflow vs DualSPHysics\n" r"$(Z - Z_\mathrm{peer})/Z_\mathrm{peer}$ [%]", fontsize=9)
    ax_err.set_xlim(0.0, ref["T"].max() + 0.1)
    ax_err.set_ylim(-2 * 100 * PEER_TOLERANCE, 2 * 100 * PEER_TOLERANCE)
    ax_err.legend(fontsize=8, ncol=4, loc="lower left")
    return fig


def write_dam_break_report(result: DamBreakResult, out_dir: Path) -> list[Path]:
    """CSVs of the front history, its comparison with the measurement (front_comparison.csv)
    and, at L/20, L/40 and L/80, with DualSPHysics (peer_comparison.csv), a one-row
    summary.csv, the resolved config, and a PNG/SVG picture."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / "front_history.csv", out_dir / "front_comparison.csv", out_dir / "summary.csv",
             out_dir / "config.json"]
    result.history.to_csv(paths[0], index=False)
    result.comparison.to_csv(paths[1], index=False)
    dam_break_summary([result]).to_csv(paths[2], index=False)
    paths[3].write_text(json.dumps(to_dict(result.config), indent=2, sort_keys=True))
    peer = peer_comparison(result)
    if peer is not None:
        paths.append(out_dir / "peer_comparison.csv")
        peer.to_csv(paths[-1], index=False)
    fig = _plot_fronts([result], "2D dam break: surge front")
    return paths + save_figure(fig, out_dir, "front", "Surge front against the peer and the experiment").files


def _coarse_to_fine(results: list[DamBreakResult]) -> list[DamBreakResult]:
    return sorted(results, key=lambda r: r.config.numerics.dp, reverse=True)


def _spacing_label(result: DamBreakResult) -> str:
    """'L/20' for dp = L / 20."""
    return f"L/{result.divisions}"


def dam_break_convergence(results: list[DamBreakResult]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Front at the measured times for each spacing, and how successive spacings differ.

    Returns (table, gaps). ``table`` has T, Z_measured and, per spacing L/d, Z_L/d and
    error_L/d (relative to the measurement). ``gaps`` has one row per pair of successive
    spacings: the largest |Z_coarse - Z_fine| over the histories up to the shortest run's end,
    and, from the second pair on, the observed order log(gap_prev / gap) / log(refinement)
    (meaningful when the refinement ratio is the same for both pairs, e.g. L/10, L/20, L/40).
    Self-convergence (gaps shrinking) says the discretisation error shrinks; the errors against
    the measurement say what the converged model leaves unexplained.
    """
    results = _coarse_to_fine(results)
    labels = [_spacing_label(r) for r in results]
    table = results[0].comparison[["T", "Z_measured"]].reset_index(drop=True)
    for r, label in zip(results, labels):
        table[f"Z_{label}"] = r.comparison["Z_sph"].to_numpy()
        table[f"error_{label}"] = r.comparison["relative_error"].to_numpy()
    t_end = min(r.history["T"].iloc[-1] for r in results)
    t = np.arange(0.0, t_end, 0.05)
    z = [np.interp(t, r.history["T"], r.history["Z"]) for r in results]
    rows = []
    for k in range(1, len(results)):
        coarse, fine = results[k - 1].config.numerics.dp, results[k].config.numerics.dp
        gap = float(np.abs(z[k - 1] - z[k]).max())
        order = math.nan
        if k >= 2:
            ratio = coarse / fine
            order = math.log(rows[-1]["max_gap_Z"] / gap) / math.log(ratio) if gap > 0 else math.inf
        rows.append({"coarse": labels[k - 1], "fine": labels[k], "dp_coarse_m": coarse, "dp_fine_m": fine,
                     "max_gap_Z": gap, "observed_order": order})
    return table, pd.DataFrame(rows)


def write_dam_break_convergence(results: list[DamBreakResult], out_dir: Path) -> list[Path]:
    """convergence.csv, convergence_gaps.csv, summary.csv (the comparison with DualSPHysics
    and the measurement per spacing) and one picture of every spacing's front."""
    out_dir.mkdir(parents=True, exist_ok=True)
    table, gaps = dam_break_convergence(results)
    paths = [out_dir / "convergence.csv", out_dir / "convergence_gaps.csv", out_dir / "summary.csv"]
    table.to_csv(paths[0], index=False)
    gaps.to_csv(paths[1], index=False)
    dam_break_summary(results).to_csv(paths[2], index=False)
    fig = _plot_fronts(results, "2D dam break: surge front against spacing")
    return paths + save_figure(fig, out_dir, "convergence", "Surge front against spacing").files


def check_fits(divisions: list[int], alpha: float) -> None:
    """Every spacing's scene fits in this machine's memory (sphflow.memory), before any is built."""
    scene = DamBreak2D()
    available = available_memory()
    for d in divisions:
        config = RunConfig(scene=scene, numerics=NumericsConfig(dp=scene.column_width / d, alpha=alpha),
                           time=TimeConfig(t_end=1.0))
        try:
            check_memory(config, f"sphflow check dam_break --divisions {d}", available, parameter="dp")
        except MemoryRefusal as err:
            raise MemoryRefusal(f"{err} (dp = L/divisions with L = {scene.column_width} m: --divisions "
                                f"= {d} is out of range for this machine)") from None


def check(out: Path, divisions: list[int], alpha: float) -> None:
    """``sphflow check dam_break``: one spacing writes its front history and comparisons in
    ``out``; several write each in ``out/L<d>``, plus the convergence table, the summary and the
    picture in ``out``. Prints what each spacing found and the files written."""
    check_fits(divisions, alpha)
    lo, hi = PEER_T_RANGE
    results, paths = [], []
    for d in divisions:
        result = run_dam_break(divisions=d, alpha=alpha)
        folder = out if len(divisions) == 1 else out / f"L{d}"
        paths += write_dam_break_report(result, folder)
        print(f"2D dam break (Koshizuka & Oka 1996), dp = L/{d}, alpha = {alpha}: "
              f"{result.particles} particles, {result.steps} steps, {result.wall_seconds:.1f} s")
        peer = peer_comparison(result)
        if peer is None:
            print(f"  DualSPHysics 5.0: no run at L/{d} (it has L/20, L/40 and L/80)")
        else:
            note = "" if alpha == 0.1 else f" (its run has alpha = 0.1, this one {alpha})"
            worst = peer["relative_error"].abs().idxmax()
            print(f"  max |error| against DualSPHysics 5.0 for {lo:g} <= T <= {hi:g}: "
                  f"{abs(peer['relative_error'][worst]):.2%} (at T = {peer['T'][worst]:.2f}){note}")
        print(f"  against the experiment (reported; both codes lead it): {result.error_at():+.1%} at "
              f"T = {LEAD_T}; max |error| for T <= 2: {result.max_relative_error(2.0):.1%}, "
              f"for T <= 3: {result.max_relative_error(3.0):.1%}")
        results.append(result)
    number = lambda v: f"{v:.3f}"
    if len(results) == 1:
        print(results[0].comparison.to_string(index=False, float_format=number))
    else:
        table, gaps = dam_break_convergence(results)
        paths += write_dam_break_convergence(results, out)
        print(table.to_string(index=False, float_format=number))
        print("successive spacings (largest difference of the front histories, observed order):")
        print(gaps.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    summary = dam_break_summary(results)
    print("per spacing: against DualSPHysics 5.0 (peer_*) and the experiment (experiment_*):")
    print(summary.drop(columns=["dp_m", "alpha"]).to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    for p in paths:
        print(f"wrote {p}")
