"""The thin orchestrator: one time step is sort -> rates -> predictor -> rates -> corrector.

It owns the particle state, the cell grid and the counters, and calls the numba kernels of
the sibling modules in order. It knows nothing of scenes, probes or files.
"""

from __future__ import annotations

import math
import time as _time
from typing import Callable

import numba
import numpy as np

from ..config import FluidConfig, NumericsConfig
from .eos import pressure_terms
from .equations import fluid_rates, shepard_density, wall_continuity
from .integrator import corrector_and_final, predictor, remove_lost_fluid, save_state, time_step
from .kernels import kernel_sigma, kernel_value
from .neighbours import CELLS_PER_SUPPORT, CellGrid, sort_by_cell
from .pair_list import WHOLE_STEP_SKIN, PairList, largest_displacement, largest_fluid_sound, largest_speed
from .pair_loop import clear_rates, clear_xsph, finish_rates, plan_step, symmetric_rates
from .shepard import filtered_density, own_terms, shepard_sums
from .state import FLUID, ParticleState


class NumericalFailure(RuntimeError):
    """The integration cannot go on (time step collapsed, no fluid left, ...)."""


class Simulation:
    """Weakly compressible SPH with dynamic boundary particles (the paper's section 1).

    ``lo``/``hi`` bound the domain: fluid that leaves it is taken out of the computation and
    counted in ``lost_left_domain``; fluid whose density leaves [rho_min, rho_max] is counted
    in ``lost_bad_density``. ``post_step`` callables (open boundaries) run after each step.

    ``pair_loop`` picks how the rates are summed: "symmetric" (default, each pair once, see
    pair_loop) or "gather" (each particle sums over its sources, see equations). Both evaluate
    the same equations; the gather form is kept as the reference the symmetric one is tested
    against and for A/B benchmarks.

    ``numerics.backend`` = "cuda" runs the steps on a GPU in the subclass
    :class:`.cuda_backend.CudaSimulation`, which always uses the gather loop;
    :func:`.backend.new_simulation` picks the class.

    ``numerics.tensile_correction`` and ``numerics.xsph_epsilon`` switch on Monaghan's tensile
    correction and XSPH in both loops (see equations; XSPH moves positions in the integrator).
    """

    PAIR_LOOPS = ("symmetric", "gather")

    #: Wall seconds spent in each phase of a step, summed over the steps, while this is a dict
    #: (``sphflow bench --profile`` sets one); None, the default, times nothing. A class
    #: attribute, so that simulations unpickled from older checkpoints have it too.
    phase_seconds: dict | None = None
    _phase_clock = 0.0

    def __init__(self, state: ParticleState, lo, hi, dims: int, fluid: FluidConfig, numerics: NumericsConfig,
                 pair_loop: str = "symmetric", body_force: tuple[float, float, float] | None = None):
        if dims not in (2, 3):
            raise ValueError(f"dims = {dims!r} is out of range: allowed 2 or 3")
        if pair_loop not in self.PAIR_LOOPS:
            raise ValueError(f"pair_loop = {pair_loop!r} is out of range: allowed one of {self.PAIR_LOOPS}")
        self.pair_loop = pair_loop
        self.state = state
        self.dims = dims
        self.fluid = fluid
        self.numerics = numerics
        self.h = numerics.h
        self.sigma = kernel_sigma(self.h, dims)
        self.grid = CellGrid(lo, hi, 2.0 * self.h, dims, CELLS_PER_SUPPORT)
        # the fluid's body force per unit mass, world axes [m/s^2]: gravity unless a scene needs
        # another (the cross-section analogue of a bend adds the centrifugal acceleration)
        force = (0.0, 0.0, -fluid.gravity) if body_force is None else tuple(float(a) for a in body_force)
        if len(force) != 3 or not all(math.isfinite(a) for a in force):
            raise ValueError(f"body_force = {body_force!r} is out of range: allowed three finite numbers [m/s^2]")
        self.gravity_grid = self.grid.in_grid_order(force)
        self.rho_floor = fluid.rho0 if numerics.wall_density_floor else 0.0
        self.rho_min = numerics.rho_min_ratio * fluid.rho0
        self.rho_max = numerics.rho_max_ratio * fluid.rho0
        self.tensile = bool(numerics.tensile_correction)
        self.inv_w_dp = 1.0 / kernel_value(numerics.dp, 1.0 / self.h, self.sigma)  # f_ij = W_ij / W(dp)
        self.xsph_eps = float(numerics.xsph_epsilon)
        self.xsph = self.xsph_eps > 0.0
        if self.xsph:
            state.enable_xsph()
        self.time = 0.0
        self.steps = 0
        self.last_dt = math.nan
        self.pair_interactions = 0
        self.particle_steps = 0  # sum over steps of the active particles (the cost measure)
        self.lost_left_domain = 0
        self.lost_bad_density = 0
        self.wall_seconds = 0.0
        self.next_sample = 0.0
        self.post_step: list[Callable[["Simulation", float], None]] = []
        self.pair_list = PairList()
        self.list_from_step_start = False  # whether the list was built at this step's t^n
        self._list_speed = math.inf  # u_max of the pair list's skin (list_skin)
        # A first sort so that n_active and the cell table are valid before the first step.
        self._sort()

    # ------------------------------------------------------------------ one step

    def _sort(self) -> None:
        """Reorder by cell, then cut the slabs of the symmetric pair loop for this step and
        share them out among the threads, by the pairs each layer had in the last evaluation.

        The plan only balances the threads: any plan is race-free (its slabs are thick enough
        whatever the particles do), so both force evaluations of a step share it.
        """
        g = self.grid
        sort_by_cell(self.state, g, self._lap if self.phase_seconds is not None else None)
        pairs = getattr(self, "layer_pairs", None)  # absent in checkpoints of older versions
        if pairs is None or len(pairs) != g.n2:
            pairs = self.layer_pairs = np.zeros(g.n2, dtype=np.int64)
        self.slabs, *schedule = plan_step(g.cell_start, g.n0 * g.n1, g.n2, pairs, g.reach, numba.get_num_threads())
        self.slab_schedule = (tuple(schedule[:2]), tuple(schedule[2:]))
        self._lap("sort: slab plan")

    def _rates(self, for_time_step: bool = False, moved_since_list: float = math.inf,
               whole_step: bool = False) -> None:
        """Evaluate the rates; ``for_time_step`` also gathers what the time step needs
        (:meth:`_courant_dt`), only in the predictor's evaluation, which sets dt.

        The predictor's evaluation (``for_time_step``) builds the step's pair list, with the
        whole step's skin when ``whole_step`` (the step ends with the Shepard filter, which
        reuses the list: pair_list.WHOLE_STEP_SKIN). Any other evaluation
        reuses it when ``moved_since_list`` [m], a bound on how much any pair's separation has
        changed since, is within the list's skin (:meth:`.pair_list.PairList.covers`), and
        builds a list of radius 2h at the present positions otherwise (the default, inf).
        """
        s, g, f, n = self.state, self.grid, self.fluid, self.numerics
        pressure_terms(s.n_active, s.rho, f.rho0, f.tait_b, f.gamma, f.sound_speed, s.p_over_rho2, s.sound)
        self._lap("equation of state")
        xyz = g.in_grid_order((s.x, s.y, s.z))
        v = g.in_grid_order((s.vx, s.vy, s.vz))
        a = g.in_grid_order((s.ax, s.ay, s.az))
        options = (self.inv_w_dp if self.tensile else None, self.xsph_eps, *self._xsph_arrays(grid_order=True))
        if self.pair_loop == "gather":
            n_moving = int(g.cell_start[g.ncells])
            self.pair_interactions += fluid_rates(
                0, n_moving, *xyz, *v, s.rho, s.mass, s.kind, s.p_over_rho2, s.sound,
                s.cell, g.cell_start, g.near_walls, g.n0, g.n1, g.n2, g.reach, self.h, self.sigma, n.alpha,
                *self.gravity_grid, *a, s.drho, s.visc_rate, *options,
            )
            self.pair_interactions += wall_continuity(
                n_moving, s.n_active, *xyz, *v, s.mass,
                s.cell, g.cell_start, g.n0, g.n1, g.n2, g.reach, self.h, self.sigma, s.drho,
            )
            self._lap("pair loop")
            return
        pairs = self._pair_list()
        if for_time_step or not pairs.covers(moved_since_list):
            skin = self.list_skin() * (WHOLE_STEP_SKIN if whole_step else 1.0) if for_time_step else 0.0
            self._build_pair_list(skin)
            self.list_from_step_start = for_time_step
        clear_rates(s.n_active, *a, s.drho)
        if self.xsph:
            clear_xsph(s.n_active, s.xsph_dvx, s.xsph_dvy, s.xsph_dvz)
        self._lap("rates: clear and finish")
        self.layer_pairs[:] = 0
        signal = None
        if for_time_step:
            signal = self.signal_speed = np.zeros(max(len(ws) - 1 for ws, _ in self.slab_schedule))
        for worker_start, slab_order in self.slab_schedule:  # colour 0, then colour 1
            self.pair_interactions += symmetric_rates(
                self.slabs, worker_start, slab_order, *xyz, *v, s.rho, s.mass, s.kind, s.p_over_rho2, s.sound,
                g.cell_start, g.n0 * g.n1, pairs.slab_first, pairs.sources, pairs.ends, self.h, self.sigma,
                n.alpha if n.alpha != 0.0 else None,
                *a, s.drho, signal, self.layer_pairs, *options,
            )
        self._lap("pair loop")
        finish_rates(s.n_active, s.kind, *a, s.drho, *self.gravity_grid)
        self._lap("rates: clear and finish")

    def _build_pair_list(self, skin: float) -> None:
        """The pair list of radius 2h + ``skin`` at the present positions, over the last sort."""
        s, g = self.state, self.grid
        self._pair_list().build(self.slabs, self.slab_schedule, g.in_grid_order((s.x, s.y, s.z)), s.cell,
                                g.cell_start, g.near_walls, (g.n0, g.n1, g.n2), g.reach, self.h, skin, s.n_total)
        self._lap("pair list")

    def _pair_list(self) -> PairList:
        pairs = getattr(self, "pair_list", None)  # absent in checkpoints of older versions
        if pairs is None:
            pairs = self.pair_list = PairList()
        return pairs

    def list_skin(self) -> float:
        """The pair list's skin s = courant h / c_max u_max [m] at the present state: a bound on
        how much any pair's separation changes over the predictor's half step (pair_list)."""
        s = self.state
        sound = largest_fluid_sound(s.n_active, s.kind, s.sound)
        if not sound > 0.0:  # no fluid: the step falls back to dt = courant h / c0
            sound = self.fluid.sound_speed
        self._list_speed = self._largest_speed(with_xsph=False)
        return self.numerics.courant * self.h / sound * self._list_speed

    def _moved_over_predictor(self, dt: float) -> float:
        """A bound on how much the predictor (which moves each particle by dt/2 u) changes any
        pair's separation: dt u_max, with u the velocity it moves fluid with (v^n, or v^n plus
        the XSPH correction just evaluated)."""
        if self.pair_loop != "symmetric":
            return math.inf
        speed = self._largest_speed(with_xsph=True) if self.xsph else getattr(self, "_list_speed", math.inf)
        return dt * speed

    def _largest_speed(self, with_xsph: bool) -> float:
        """Largest speed of a moving particle, with the XSPH correction when asked and on."""
        s = self.state
        dv = self._xsph_arrays() if with_xsph else (None, None, None)
        return largest_speed(s.n_active, s.kind, s.vx, s.vy, s.vz, *dv)

    def _lap(self, phase: str) -> None:
        """Add the wall time since the previous lap to ``phase_seconds[phase]`` (when profiling).

        numba's parallel loops return only when every thread is done, so the time between two
        laps is that of the kernels called between them."""
        laps = self.phase_seconds
        if laps is None:
            return
        now = _time.perf_counter()
        laps[phase] = laps.get(phase, 0.0) + (now - self._phase_clock)
        self._phase_clock = now

    def _xsph_arrays(self, grid_order: bool = False):
        """The XSPH corrections (world axes, or the grid's), or three None when XSPH is off.

        None, not empty arrays, so that numba compiles the kernels without the XSPH code."""
        if not self.xsph:
            return (None, None, None)
        s = self.state
        dv = (s.xsph_dvx, s.xsph_dvy, s.xsph_dvz)
        return self.grid.in_grid_order(dv) if grid_order else dv

    def _args_state(self):
        s = self.state
        return (s.x, s.y, s.z, s.vx, s.vy, s.vz, s.rho, s.x_n, s.y_n, s.z_n, s.vx_n, s.vy_n, s.vz_n, s.rho_n)

    def step(self) -> float:
        """Advance one time step; returns dt [s]."""
        t0 = self._phase_clock = _time.perf_counter()
        s = self.state
        self._remove_lost_fluid()  # before anything reads a state changed from outside
        self._lap("remove lost fluid")
        self._sort()
        n = s.n_active
        if n == 0 or (s.count(FLUID) == 0 and not self.post_step):
            raise NumericalFailure("no fluid particles left in the domain")
        self.particle_steps += n
        save_state(n, *self._args_state())
        self._lap("integration")
        every = self.numerics.shepard_every
        shepard = bool(every) and (self.steps + 1) % every == 0  # this step ends with the filter
        self._rates(for_time_step=True, whole_step=shepard)
        dt = self._courant_dt()
        if not (dt > 0.0 and math.isfinite(dt)):
            if dt == math.inf:  # no fluid forces at all (e.g. only walls and buffer so far)
                dt = self.numerics.courant * self.h / self.fluid.sound_speed
            else:
                raise NumericalFailure(f"time step is {dt!r} at t = {self.time:.6g} s (step {self.steps})")
        half = 0.5 * dt
        xsph = self._xsph_arrays()
        moved = self._moved_over_predictor(dt)
        predictor(n, s.kind, half, *self._args_state(), s.ax, s.ay, s.az, s.drho, self.rho_floor, *xsph)
        self._lap("integration")
        self._rates(moved_since_list=moved)
        corrector_and_final(n, s.kind, half, *self._args_state(), s.ax, s.ay, s.az, s.drho, self.rho_floor, *xsph)
        self._lap("integration")
        self._remove_lost_fluid()  # before the Shepard filter or the next step can spread a bad value
        self._lap("remove lost fluid")
        self.steps += 1
        if shepard:
            self.apply_shepard_filter(reuse_list=True)
            self._lap("Shepard filter")
        self.time += dt
        self.last_dt = dt
        for hook in self.post_step:
            hook(self, dt)
        self._lap("open boundaries and hooks")
        self.wall_seconds += _time.perf_counter() - t0
        return dt

    def _courant_dt(self) -> float:
        """dt after the predictor's rates (:func:`.integrator.time_step`)."""
        s, courant = self.state, self.numerics.courant
        if self.pair_loop == "gather":
            return time_step(s.n_active, s.kind, s.ax, s.ay, s.az, s.sound, s.visc_rate, 0.0, self.h, courant)
        signal = float(self.signal_speed.max())
        return time_step(s.n_active, s.kind, s.ax, s.ay, s.az, s.sound, None, signal, self.h, courant)

    def _remove_lost_fluid(self) -> None:
        s, lo, hi = self.state, self.grid.lo, self.grid.hi
        left, bad = remove_lost_fluid(s.n_active, s.kind, s.x, s.y, s.z, s.vx, s.vy, s.vz, lo[0], lo[1], lo[2],
                                      hi[0], hi[1], hi[2], s.rho, self.rho_min, self.rho_max)
        self.lost_left_domain += left
        self.lost_bad_density += bad

    def apply_shepard_filter(self, reuse_list: bool = False) -> None:
        """Replace fluid densities by their Shepard-filtered values (the paper's Eqs. 6-7).

        With the symmetric pair loop the sums run over a pair list (:mod:`.shepard`): with
        ``reuse_list``, the step's, if it was built at the step's start and its skin covers
        the step's move (twice the largest displacement since t^n); else one built now. The
        gather loop keeps the gather form (:func:`.equations.shepard_density`).
        """
        s, g = self.state, self.grid
        n = s.n_active
        xyz = g.in_grid_order((s.x, s.y, s.z))
        if self.pair_loop == "gather":
            shepard_density(n, *xyz, s.rho, s.mass, s.kind, s.cell,
                            g.cell_start, g.n0, g.n1, g.n2, g.reach, self.h, self.sigma, s.scratch)
            s.rho[:n] = s.scratch[:n]
            return
        pairs = self._pair_list()
        reusable = reuse_list and getattr(self, "list_from_step_start", False)
        if not (reusable and pairs.covers(2.0 * largest_displacement(n, s.kind, s.x, s.y, s.z, s.x_n, s.y_n, s.z_n))):
            self._build_pair_list(0.0)
        numerator, denominator = s.scratch, s.scratch_shepard
        own_terms(n, s.rho, s.mass, kernel_value(0.0, 1.0 / self.h, self.sigma), numerator, denominator)
        for worker_start, slab_order in self.slab_schedule:
            shepard_sums(self.slabs, worker_start, slab_order, *xyz, s.rho, s.mass, s.kind, g.cell_start, g.n0 * g.n1,
                         pairs.slab_first, pairs.sources, pairs.ends, self.h, self.sigma, numerator, denominator)
        filtered_density(n, s.kind, numerator, denominator, s.rho)

    # ------------------------------------------------------------------ driving

    def run(self, t_end: float, sample: Callable[["Simulation"], None] | None = None,
            sample_interval: float | None = None, max_steps: int = 0,
            stop: Callable[["Simulation"], bool] | None = None, first_sample: float | None = None) -> None:
        """Step until ``t_end`` (or ``max_steps``, or ``stop(sim)`` returns True).

        ``sample(sim)`` is called at ``first_sample`` (default: now) and then each time the
        simulated time passes a further ``sample_interval``. The time of the next sample is
        kept in ``self.next_sample``, so that a run resumed from a checkpoint passes it back as
        ``first_sample`` and samples at the same times as the uninterrupted run.
        """
        self.next_sample = self.time if first_sample is None else first_sample
        while self.time < t_end and not (max_steps and self.steps >= max_steps):
            if sample is not None and self.time >= self.next_sample:
                sample(self)
                self.next_sample += sample_interval if sample_interval else math.inf
            self.step()
            if stop is not None and stop(self):
                break
        if sample is not None and self.time >= self.next_sample:
            sample(self)

    # ------------------------------------------------------------------ figures

    @property
    def backend(self) -> str:
        """Where the steps run: "cpu" here, "cuda" for :class:`.cuda_backend.CudaSimulation`."""
        return self.numerics.backend

    @property
    def n_active(self) -> int:
        """Particles taking part in the step (read without copying any state off a device)."""
        return self.state.n_active

    @property
    def n_total(self) -> int:
        """Particle slots (read without copying any state off a device)."""
        return self.state.n_total

    def nbytes(self) -> int:
        """Memory held by the particle arrays, the cell table and the pair list."""
        return self.state.nbytes() + self.grid.nbytes() + self._pair_list().nbytes()

    def fluid_arrays(self) -> dict[str, np.ndarray]:
        """Copies of the active fluid particles' positions, velocities and densities."""
        s = self.state
        m = s.kind[: s.n_active] == FLUID
        return {k: getattr(s, k)[: s.n_active][m].copy() for k in ("x", "y", "z", "vx", "vy", "vz", "rho", "mass", "pid")}
