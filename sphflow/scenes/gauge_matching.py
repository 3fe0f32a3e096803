"""The buffer column of a conduit scene, and matching the depth at the gauge to h0 by measurement.

The reference paper chose the buffer depth h_b by trial and error so that the depth measured at the
gauging section equals h0 (issue 3, item 6). Here a controller does it during spin-up.

The knob. With the discharge Q prescribed, a column is fixed by the number n of particles in
one of its slices: V_b = Q / (n dp^2) keeps Q exact on the lattice, and the column's specific
energy E(n) = top(n) + V_b^2 / (2 g) falls as n grows on the supercritical branch. Between whole
rows, a partial top row holds particles of the next row spread evenly over its width, in
symmetric pairs (:func:`spread_over_row`), so n moves in steps of 2 particles (about 1% of n
at dp = 7.5 mm) rather than a whole row (8% of h0 there). ``top`` is the column's free surface: the top of its highest full row of cells
plus the partial row's share of a row.

The first guess (no measurement yet) is the reference paper's: the column moves at the uniform-flow
velocity V0, i.e. it holds as many particles per slice as the uniform flow at h0 does on the
same lattice (the supercritical column nearest to that). Matching the column's specific energy
to the uniform flow's instead (Bernoulli across a frictionless transition) was tried first and
is worse: the transition loses head, and in the straight pipe at dp = 10 mm the energy-matched
column (106 particles, near the critical depth of the column, which is inset delta_z from the
wall all round) gave a gauge depth 7% above h0 that sloshed by +-5%, the V0 column (98) one
2% above, and 90 particles 3% below, steady to +-1%.

The loop (:class:`GaugeDepthController`, a post-step hook). Supercritical flow carries
information only downstream; a change of the column reaches the gauge along both
characteristics, the slower at V - c with c = sqrt(g A / b). After each change the controller
waits ``DELAY_SAFETY`` x distance / (V - c), averages the gauge depth over ``AVERAGING_S``, and,
if the mean misses h0 by more than the tolerance, moves the column energy by
dE = (h0 - mean) dE/dh, with dE/dh = 1 - F^2 (specific energy at fixed Q,
F^2 = Q^2 b / (g A^3)) and the error capped at MAX_STEP h0. The analytic slope, not a secant
through two measurements: the measured depths are noisy, and a secant through noise can send
the column far off. The new column is the one nearest that energy on the side the measurement
asks for, so each correction moves by at least one column even where the step is finer than the
lattice's. It stops when matched, when no column lies further that way, when h0 lies between
two columns it has measured (keeping the closer), when a change could no longer be measured or
leave the run ``settle_time`` after it (carried through the bend, then the steady windows)
before t_end, or after ``max_corrections`` changes. It does
not start when the wait alone would take more than half the run (near-critical inflow, where
V - c -> 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..hydraulics import classical_froude_number
from ..sph.eos import hydrostatic_density
from .pipe_geometry import water_column

#: Waiting time after a change, as a multiple of the slow characteristic's travel time to the gauge.
DELAY_SAFETY = 1.2
#: Length of the gauge-depth average that each decision uses [s]: the gauge depth swings by
#: several per cent over about 0.1 s during spin-up (measured in the straight pipe at dp = 10 mm).
AVERAGING_S = 0.1
#: Largest depth error one correction acts on, relative to h0: a larger jump of the column
#: sends a surge down the pipe that the next measurement would mistake for the new state.
MAX_STEP = 0.05
#: Sampling interval of the gauge depth [s] (the run files' default output interval).
SAMPLE_INTERVAL_S = 0.01


@dataclass(frozen=True)
class Column:
    """One buffer slice: ``template`` holds (eta, zeta) of its particles, zeta above the invert."""

    particles: int
    rows: int
    extra: int
    template: np.ndarray
    top: float

    def velocity(self, discharge: float, dp: float) -> float:
        return discharge / (self.particles * dp * dp)

    def energy(self, discharge: float, dp: float, gravity: float) -> float:
        """Specific energy [m]: the free surface (hydrostatic head) plus V_b^2 / 2g."""
        v = self.velocity(discharge, dp)
        return self.top + v * v / (2.0 * gravity)

    def density(self, rho0: float, tait_b: float, gamma: float, gravity: float) -> np.ndarray:
        """Hydrostatic density of each particle below ``top`` (rho0 at and above it)."""
        return hydrostatic_density(self.top - self.template[:, 1], rho0, tait_b, gamma, gravity)


def row_top(dp: float, offset: float, rows: int) -> float:
    """Top of ``rows`` full rows of cells: row j sits at offset - dp/2 + j dp, its cell dp high."""
    return offset - dp + rows * dp


@lru_cache(maxsize=64)
def _full_columns(diameter: float, dp: float, offset: float) -> tuple[np.ndarray, ...]:
    """Templates of 0, 1, 2, ... full rows up to the crown."""
    out = [np.zeros((0, 2))]
    rows = 1
    while row_top(dp, offset, rows) <= diameter + 1e-9 * dp:
        # half a cell of slack against round-off: the next row would need a whole cell more
        out.append(water_column(diameter, dp, row_top(dp, offset, rows) + 0.5 * dp, offset))
        rows += 1
    return tuple(out)


def full_rows_column(diameter: float, dp: float, offset: float, rows: int) -> Column:
    templates = _full_columns(diameter, dp, offset)
    if not 1 <= rows < len(templates) or len(templates[rows]) == 0:
        raise ValueError(f"rows = {rows!r} is out of range: allowed 1..{len(templates) - 1} rows holding particles")
    t = templates[rows]
    return Column(len(t), rows, 0, t.copy(), row_top(dp, offset, rows))


def column_with(diameter: float, dp: float, offset: float, particles: int) -> Column:
    """The column of ``particles`` per slice: full rows, then central pairs of the next row."""
    templates = _full_columns(diameter, dp, offset)
    counts = [len(t) for t in templates]
    smallest = min(c for c in counts if c > 0)
    if not smallest <= particles <= counts[-1]:
        raise ValueError(f"particles = {particles!r} is out of range: allowed {smallest}..{counts[-1]}")
    rows = max(r for r in range(1, len(counts)) if counts[r] <= particles)
    extra = particles - counts[rows]
    if extra == 0:
        return full_rows_column(diameter, dp, offset, rows)
    below = templates[rows]
    nxt = templates[rows + 1]
    row = nxt[nxt[:, 1] > (below[:, 1].max() if len(below) else -math.inf) + 0.5 * dp]
    template = np.concatenate([below, spread_over_row(row, extra)])
    return Column(particles, rows, extra, template, row_top(dp, offset, rows) + dp * extra / len(row))


def spread_over_row(row: np.ndarray, extra: int) -> np.ndarray:
    """``extra`` of a row's lattice points, spread evenly over its width in symmetric pairs (an odd
    one at the centre-most free point).

    Spread, not bunched at the centre: a partial row of central particles is a hump one dp high
    on a flat column, which spreads sideways after the inflow section and leaves a standing
    cross-wave in the frictionless approach flow (straight pipe at dp = 10 mm, 2026-12-17:
    the wall bands 2.0 dp above the centreline 0.35 m downstream with a central partial row,
    1.7 dp with full rows only, at delta_z = 2 dp). Spread, the row's share of a cell is the
    same across the column, which is what :attr:`Column.top` assumes.
    """
    half = row[row[:, 0] > 0.0]
    half = half[np.argsort(half[:, 0])]
    pairs = min(extra // 2, len(half))
    picks = ((np.arange(pairs) + 0.5) * len(half) / max(pairs, 1)).astype(int)
    chosen = half[picks]
    out = [chosen, chosen * np.array([-1.0, 1.0])]
    if extra - 2 * pairs:
        free = np.setdiff1d(np.arange(len(half)), picks)
        out.append(half[free[:extra - 2 * pairs]])
    return np.concatenate(out)


def supercritical_counts(diameter: float, dp: float, offset: float, discharge: float, gravity: float) -> list[int]:
    """Particle counts of the columns on the supercritical branch (energy falling with n)."""
    templates = _full_columns(diameter, dp, offset)
    counts = [len(t) for t in templates]
    candidates = []
    for rows in range(1, len(counts) - 1):
        if counts[rows] > 0:
            candidates.extend(range(counts[rows], counts[rows + 1], 2))
    candidates.append(counts[-1])
    out, previous = [], math.inf
    for n in candidates:
        energy = column_with(diameter, dp, offset, n).energy(discharge, dp, gravity)
        if energy > previous:  # past the critical depth
            break
        out.append(n)
        previous = energy
    return out


def next_column(diameter: float, dp: float, offset: float, discharge: float, gravity: float,
                particles: int, target_energy: float, lower_energy: bool) -> Column | None:
    """The supercritical column nearest in energy to ``target_energy`` among those on one side of
    the column of ``particles`` per slice: more particles (lower energy) or fewer (higher).

    Restricting the choice to that side makes every correction move the column the way the
    measurement asks, by at least one column even where the step is finer than the lattice.
    None where no column lies on that side.
    """
    counts = supercritical_counts(diameter, dp, offset, discharge, gravity)
    side = [n for n in counts if (n > particles if lower_energy else n < particles)]
    if not side:
        return None
    best = min(side, key=lambda n: abs(column_with(diameter, dp, offset, n).energy(discharge, dp, gravity)
                                       - target_energy))
    return column_with(diameter, dp, offset, best)


def uniform_velocity_column(diameter: float, dp: float, offset: float, h0: float, discharge: float,
                            gravity: float) -> Column:
    """The supercritical column nearest in particles per slice to uniform flow at h0 (V_b = V0)."""
    uniform = len(water_column(diameter, dp, h0 + 1e-9 * dp, dp))
    counts = supercritical_counts(diameter, dp, offset, discharge, gravity)
    return column_with(diameter, dp, offset, min(counts, key=lambda n: (abs(n - uniform), n)))


def energy_slope(depth: float, diameter: float, discharge: float, gravity: float) -> float:
    """dE/dh = 1 - F^2 at fixed discharge (negative for supercritical flow)."""
    return 1.0 - float(classical_froude_number(discharge, depth, diameter, gravity)) ** 2


class GaugeDepthController:
    """Post-step hook that adjusts the buffer column until the gauge depth is h0 (see module doc).

    ``probe`` is a SectionProbe of the gauge section alone; ``inflow`` the BufferInflow hook;
    ``distance`` from the inflow section to the gauge [m]; ``slow_speed`` V - c [m/s].
    """

    def __init__(self, inflow, probe, column: Column, *, diameter: float, dp: float, offset: float, h0: float,
                 discharge: float, gravity: float, density_args: tuple, distance: float, slow_speed: float,
                 tolerance: float, max_corrections: int, t_end: float = math.inf, settle_time: float = 0.0):
        self.inflow, self.probe, self.column = inflow, probe, column
        self.diameter, self.dp, self.offset = diameter, dp, offset
        self.h0, self.discharge, self.gravity = h0, discharge, gravity
        self.density_args = density_args
        self.delay = DELAY_SAFETY * distance / slow_speed
        self.tolerance = tolerance
        self.max_corrections = max_corrections
        self.t_end, self.settle_time = t_end, settle_time
        self.corrections = 0
        self.last_change = 0.0
        self.measure_from = self.delay
        self.next_sample = 0.0
        self.samples: list[float] = []
        self.history: list[dict] = []  # one entry per decision
        self.done = False
        self.matched = False
        self.outcome = "running"
        self.started_from = "uniform velocity V0"
        if self.delay + AVERAGING_S > 0.5 * t_end:
            # Near-critical inflow: V - c is small and a change needs most of the run to reach
            # the gauge. Matching would hold off steady-state detection to no purpose.
            self._finish(False, f"not attempted: the slow characteristic (V - c = {slow_speed:.3g} m/s) needs "
                                f"{self.delay:.3g} s to reach the gauge, more than half of t_end = {t_end:.3g} s")

    def start_from(self, particles: int, sim, source: str) -> None:
        """Begin from a known column (the cache) instead of the V0 column."""
        self._apply(column_with(self.diameter, self.dp, self.offset, particles), sim)
        self.last_change = sim.time
        self.started_from = source

    def _apply(self, column: Column, sim) -> None:
        self.column = column
        rho = column.density(*self.density_args)
        self.inflow.replace_column(column.template, rho, column.velocity(self.discharge, self.dp), sim)

    def __call__(self, sim, dt: float) -> None:
        if self.done or sim.time < self.next_sample:
            return
        self.next_sample = sim.time + SAMPLE_INTERVAL_S
        if sim.time < self.measure_from:
            return
        self.samples.append(float(self.probe.sample(sim.state)["depth"][0]))
        if sim.time < self.measure_from + AVERAGING_S:
            return
        finite = [d for d in self.samples if math.isfinite(d)]
        self.samples = []
        mean = float(np.mean(finite)) if finite else math.nan
        energy = self.column.energy(self.discharge, self.dp, self.gravity)
        self.history.append({"time_s": sim.time, "particles_per_slice": self.column.particles,
                             "column_energy_m": energy, "gauge_depth_m": mean,
                             "gauge_depth_std_m": float(np.std(finite)) if finite else math.nan})
        if not math.isfinite(mean):
            return self._finish(False, "the gauge section held no water")
        if abs(mean - self.h0) <= self.tolerance * self.h0:
            return self._finish(True, "matched")
        if self.corrections >= self.max_corrections:
            return self._finish(False, f"not matched after {self.corrections} corrections")
        slope = energy_slope(mean, self.diameter, self.discharge, self.gravity)
        error = min(max(self.h0 - mean, -MAX_STEP * self.h0), MAX_STEP * self.h0)
        target = energy + error * slope
        needed = max(self.delay + AVERAGING_S, self.settle_time)  # to measure a change, to settle after it
        if sim.time + needed > self.t_end:
            return self._finish(False, f"no time left for a correction at t = {sim.time:.3g} s: the run needs "
                                       f"{needed:.3g} s after a change, and t_end = {self.t_end:.3g} s")
        column = next_column(self.diameter, self.dp, self.offset, self.discharge, self.gravity,
                             self.column.particles, target, lower_energy=target < energy)
        if column is None:
            return self._finish(False, "no column on the lattice lies further towards the target energy")
        if any(entry["particles_per_slice"] == column.particles for entry in self.history):
            # h0 lies between two columns already measured: keep the closer one and stop
            best = min(self.history, key=lambda entry: abs(entry["gauge_depth_m"] - self.h0))
            if best["particles_per_slice"] != self.column.particles:
                self._apply(column_with(self.diameter, self.dp, self.offset, best["particles_per_slice"]), sim)
                self.last_change = sim.time
            return self._finish(False, "h0 lies between two measured columns of the lattice; the closer is kept")
        self._apply(column, sim)
        self.corrections += 1
        self.last_change = sim.time
        self.measure_from = sim.time + self.delay

    @property
    def next_reading_s(self) -> float:
        """Simulated time at which the next gauge reading (a mean over AVERAGING_S) is complete."""
        return self.measure_from + AVERAGING_S

    def _finish(self, matched: bool, outcome: str) -> None:
        self.done, self.matched, self.outcome = True, matched, outcome

    def record(self) -> dict:
        """What the run file keeps about the matching."""
        return {"outcome": self.outcome, "matched": self.matched, "corrections": self.corrections,
                "started_from": self.started_from, "particles_per_slice": self.column.particles,
                "column_rows": self.column.rows, "column_extra": self.column.extra,
                "last_change_s": self.last_change, "tolerance": self.tolerance, "history": self.history}
