"""The CUDA backend against the CPU backend, in numba's CUDA simulator (no GPU needed).

Under NUMBA_ENABLE_CUDASIM=1 numba-cuda runs the backend's kernels (sphflow.sph.cuda_backend)
as Python on the CPU: the same kernels, launches, shared memory, barriers and atomics a GPU
would run, only slowly, so the scenes are tiny (about 160 and 500 particles, a few steps).

Tolerance: 1e-10 of the largest magnitude of each array. Both backends evaluate the same
formulae in float64 (the kernels call the CPU loops' per-particle bodies, compiled from the same
source), in the same particle order (the device sort is stable like the CPU's, which the exact
layout checks below confirm). What differs is the order of the pair sums (the CPU default is
the symmetric loop; the device gathers like the CPU's gather loop), the CPU's fastmath
reassociation and fused multiply-adds: each moves a sum of ~40 terms by ~1e-15 relative, and
a few steps carry that forward without growth to speak of. A missing or doubled pair, a wrong
sign, a slot written by two threads or a stage run on the wrong particles moves a rate by one
pair term, ~1e-2 of its largest value, and a state after a step by far more than 1e-10.
"""

from __future__ import annotations

import os
import pickle
import sys
import threading
from dataclasses import replace

import numba
import numpy as np
import pytest

# The simulator must be chosen before numba.cuda is first imported (no other test imports it).
os.environ.setdefault("NUMBA_ENABLE_CUDASIM", "1")
numba.config.reload_config()
pytest.importorskip("numba_cuda", reason="numba-cuda is not installed (pip install -e '.[cuda]')")

from sphflow.api import build_simulation  # noqa: E402
from sphflow.config import NumericsConfig, RunConfig, TimeConfig  # noqa: E402
from sphflow.scenes import DamBreak2D, HydrostaticTank  # noqa: E402
from sphflow.sph.integrator import time_step  # noqa: E402
from sphflow.sph.simulation import Simulation  # noqa: E402
from sphflow.sph.state import FLUID, WALL  # noqa: E402

cuda_backend = pytest.importorskip("sphflow.sph.cuda_backend")

TOL = 1e-10
STATE = ("x", "y", "z", "vx", "vy", "vz", "rho")
STEP_RATES = ("ax", "ay", "az", "drho")  # what a step leaves on both backends
RATES = STEP_RATES + ("visc_rate",)  # the gather loops' per-particle viscous rate too
XSPH = ("xsph_dvx", "xsph_dvy", "xsph_dvz")


@pytest.fixture(autouse=True, scope="module")
def short_switch_interval():
    """The simulator runs each CUDA thread of a block as a Python thread and polls them from the
    launching one, so most of its time is the GIL passed between them: with a 0.1 ms switch
    interval instead of Python's 5 ms the conduit test below took 27 s of CPU instead of 36 s
    (docs/performance.md; 50 ms: 93 s). The order the threads run in was never fixed (the
    simulator leaves it to the OS), so nothing checked here depends on it."""
    before = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)
    yield
    sys.setswitchinterval(before)


@pytest.fixture(autouse=True, scope="module")
def shared_arrays_allocated_once_per_block():
    """The simulator's ``cuda.shared.array`` looks a block's array up by source line and, when it
    finds none, allocates one with ``np.empty`` and stores it, without a lock. Two threads of a
    block that both miss each allocate their own array, and the threads that keep the first one
    then reduce over slots nobody wrote: uninitialised memory. Twice in two days one test here
    failed under xdist and passed alone, the second time with an int64 overflow in
    ``k_sum_into``'s shared-memory sum of int32 counts (every count is written, so only a slot of
    the shared array can hold garbage). That race is the only cause found; it did not recur on
    demand (2026-12-18: 1,600 launches of ``k_sum_into`` alone and 400 beside two busy processes
    all summed right), so this is the fix of a likely cause, not a proven one. A real GPU has one
    shared array per block, so the lock only gives the simulator the semantics the kernels are
    written for; it changes nothing they compute."""
    from numba.core import types
    from numba.cuda.simulator.kernelapi import FakeCUDAShared
    from numba.np import numpy_support

    unlocked = FakeCUDAShared.array
    lock = threading.Lock()

    def array(self, shape, dtype, alignment=None):
        if shape == 0 or alignment is not None:  # dynamic shared memory, or the simulator's error
            return unlocked(self, shape, dtype, alignment)
        caller = sys._getframe(1)  # the simulator's key: the kernel's file and line
        key = (caller.f_code.co_filename, caller.f_lineno)
        with lock:
            if key not in self._allocations:
                as_numpy = numpy_support.as_dtype(dtype) if isinstance(dtype, types.Type) else dtype
                self._allocations[key] = np.empty(shape, as_numpy)
            return self._allocations[key]

    FakeCUDAShared.array = array
    yield
    FakeCUDAShared.array = unlocked


def pair(config: RunConfig):
    """The same scene built twice: on the CPU backend and on the CUDA backend."""
    cpu, _ = build_simulation(config)
    gpu, _ = build_simulation(replace(config, numerics=replace(config.numerics, backend="cuda")))
    assert type(cpu) is Simulation and isinstance(gpu, cuda_backend.CudaSimulation)
    assert gpu.backend == "cuda" and cpu.backend == "cpu"
    return cpu, gpu


def assert_close(name, got, want):
    scale = np.abs(want).max()
    assert np.abs(got - want).max() <= TOL * scale, (name, np.abs(got - want).max(), scale)


def assert_same_layout(cpu, gpu):
    """Same particles in the same slots, same cell table: exact."""
    c, g = cpu.state, gpu.state
    assert g.n_active == c.n_active == gpu.n_active
    for name in ("pid", "kind", "cell"):
        assert np.array_equal(getattr(g, name)[: c.n_active], getattr(c, name)[: c.n_active]), name
    ncells = cpu.grid.ncells
    assert np.array_equal(gpu.grid.cell_start[: 2 * ncells + 1], cpu.grid.cell_start[: 2 * ncells + 1])
    assert np.array_equal(gpu.grid.near_walls, cpu.grid.near_walls)


def compare_rates(cpu, gpu):
    """Every rate of one force evaluation at the same state, against both CPU pair loops."""
    counted = (cpu.pair_interactions, gpu.pair_interactions)
    before = gpu.pair_interactions
    gpu._rates()
    gpu._read_counters()
    g = gpu.state
    n = g.n_active
    moving = g.kind[:n] != WALL
    keys = RATES + (XSPH if gpu.xsph else ())
    dt_gpu = time_step(n, g.kind, g.ax, g.ay, g.az, g.sound, g.visc_rate, 0.0, gpu.h, gpu.numerics.courant)
    for loop in ("symmetric", "gather"):
        cpu.pair_loop = loop
        pairs_before = cpu.pair_interactions
        cpu._rates(for_time_step=True)
        assert gpu.pair_interactions - before == cpu.pair_interactions - pairs_before > 0
        assert_close(f"dt ({loop})", np.array([cpu._courant_dt()]), np.array([dt_gpu]))
        c = cpu.state
        for k in keys:
            if k == "visc_rate" and loop == "symmetric":
                continue  # the symmetric loop keeps only the time step's maximum (checked as dt)
            # walls take only drho; the CPU's gather loop leaves their other slots as they were
            rows = slice(None) if (k == "drho" or loop == "symmetric") else moving
            assert_close(f"{k} ({loop})", getattr(g, k)[:n][rows], getattr(c, k)[:n][rows])
    cpu.pair_loop = "symmetric"
    cpu.pair_interactions, gpu.pair_interactions = counted  # this evaluation is no part of a step
    assert not np.any(g.ax[:n][g.kind[:n] == WALL]) and not np.any(g.visc_rate[:n][g.kind[:n] == WALL])


def compare_states(cpu, gpu):
    assert_same_layout(cpu, gpu)
    c, g = cpu.state, gpu.state
    n = c.n_active
    for k in STATE + STEP_RATES + (XSPH if gpu.xsph else ()):  # dt through last_dt below
        assert_close(k, getattr(g, k)[:n], getattr(c, k)[:n])
    assert abs(gpu.time - cpu.time) <= TOL * cpu.time and abs(gpu.last_dt - cpu.last_dt) <= TOL * cpu.last_dt
    assert (gpu.steps, gpu.particle_steps, gpu.pair_interactions, gpu.lost_left_domain, gpu.lost_bad_density) == \
        (cpu.steps, cpu.particle_steps, cpu.pair_interactions, cpu.lost_left_domain, cpu.lost_bad_density)


def test_dam_break_2d_rates_and_steps_match_the_cpu_backend():
    """2D dam break at dp = 18 mm (about 300 particles): layout after the sort, every rate, then four
    steps with a Shepard filter every second step (so the filter runs twice)."""
    config = RunConfig(scene=DamBreak2D(), numerics=NumericsConfig(dp=0.146 / 8, shepard_every=2),
                       time=TimeConfig(t_end=0.1))
    cpu, gpu = pair(config)
    assert_same_layout(cpu, gpu)
    compare_rates(cpu, gpu)
    for _ in range(4):
        dt_gpu, dt_cpu = gpu.step(), cpu.step()
        assert abs(dt_gpu - dt_cpu) <= TOL * dt_cpu
    compare_states(cpu, gpu)
    compare_rates(cpu, gpu)  # at a state in motion: the walls now take a continuity rate
    g = gpu.state
    assert np.any(g.drho[: g.n_active][g.kind[: g.n_active] == WALL])
    assert cpu.state.count(FLUID) == gpu.state.count(FLUID) > 100
    assert np.abs(cpu.state.vz[: cpu.state.n_active]).max() > 1e-3  # the column has started to fall


def test_tank_3d_with_options_matches_the_cpu_backend_through_samples_and_a_checkpoint():
    """3D hydrostatic tank (about 500 particles) with the tensile correction and XSPH: every rate,
    then steps through Simulation.run with a probe that reads sim.state at each sample, a
    pickle round trip (a checkpoint) half way, and the state after the steps."""
    config = RunConfig(scene=HydrostaticTank(dims=3, width=0.06, breadth=0.04, water_depth=0.05, freeboard=0.01),
                       numerics=NumericsConfig(dp=0.01, tensile_correction=True, xsph_epsilon=0.5, alpha=0.1),
                       time=TimeConfig(t_end=1.0))
    cpu, gpu = pair(config)
    assert gpu.xsph and gpu.tensile and gpu.dims == 3
    assert 300 <= gpu.state.n_total <= 800
    assert_same_layout(cpu, gpu)
    compare_rates(cpu, gpu)

    def probe(samples):
        return lambda sim: samples.append(sim.fluid_arrays())

    samples_cpu, samples_gpu = [], []
    interval = 1.5e-4  # the first steps take dt ~ 0.3 h / c0 = 1e-4 s: samples at t = 0 and after step 2
    cpu.run(1.0, sample=probe(samples_cpu), sample_interval=interval, max_steps=2)
    gpu.run(1.0, sample=probe(samples_gpu), sample_interval=interval, max_steps=2)
    gpu = pickle.loads(pickle.dumps(gpu))  # a checkpoint: host state only, back on the device next step
    assert gpu._d == {}
    cpu = pickle.loads(pickle.dumps(cpu))
    for _ in range(2):
        gpu.step()
        cpu.step()
    compare_states(cpu, gpu)
    assert len(samples_gpu) == len(samples_cpu) >= 2
    for got, want in zip(samples_gpu, samples_cpu):
        assert np.array_equal(got["pid"], want["pid"])
        for k in STATE:
            assert_close(f"sample {k}", got[k], want[k])


def test_device_figures():
    """The bench's device figures: a device name, and device bytes per particle that count every
    per-particle array (at least the CPU state's carried, step and rate arrays)."""
    config = RunConfig(scene=DamBreak2D(), numerics=NumericsConfig(dp=0.146 / 4, backend="cuda"),
                       time=TimeConfig(t_end=0.1))
    gpu, _ = build_simulation(config)
    assert "simulator" in cuda_backend.device_name().lower()
    per_particle = gpu.nbytes() / gpu.state.n_total
    # 8 B x (7 state + 7 at t^n + 5 rates + 2 EOS + spare) + ints: well over 150 B, under 1 kB here
    assert 150 < per_particle < 1000


def test_device_sort_pieces_scan_and_stabilise():
    """The sort's scan across tiles (and its recursion) against np.cumsum, and the per-cell
    insertion sort on ranges written in reverse: the tiny scenes above, with one or two particles
    per cell, rarely give the atomic scatter a wrong order to repair."""
    from types import SimpleNamespace

    from numba import cuda

    rng = np.random.default_rng(22)
    for n in (1, 47, 1000, 5000):
        values = rng.integers(0, 9, n).astype(np.int32)
        d = cuda.to_device(values)
        holder = SimpleNamespace(_d={})
        holder._scan = lambda a, m: cuda_backend.CudaSimulation._scan(holder, a, m)
        holder._scan(d, n)
        assert np.array_equal(d.copy_to_host(), np.cumsum(values)), n
    sizes = rng.integers(0, 12, 40)
    cell_start = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int32)
    order = np.concatenate([np.arange(a, b)[::-1] for a, b in zip(cell_start[:-1], cell_start[1:])]).astype(np.int32)
    d_order = cuda.to_device(order)
    cuda_backend.k_stabilise[cuda_backend.blocks(40), cuda_backend.BLOCK](40, cuda.to_device(cell_start), d_order)
    assert np.array_equal(d_order.copy_to_host(), np.arange(cell_start[-1]))


@pytest.mark.xdist_group("cuda_bench")  # long, and shares no module fixture: a unit of its own (tests/conftest.py)
def test_bench_figures_name_the_backend_and_device(capsys):
    """``sphflow bench --backend cuda``: the CPU bench's figures plus the device (the simulator
    here), on a scene small enough for the simulator; --compare-backends is one comparison."""
    from sphflow.checks import bench

    fig = bench.time_steps(bench.settled_simulation(0.06, 0.0, backend="cuda"), steps=1)
    assert fig["backend"] == "cuda" and fig["pair_loop"] == "gather" and "simulator" in fig["device"].lower()
    assert fig["steps"] == 1 and fig["pair_interactions"] > 0 and fig["particle_steps_per_s"] > 0
    text = bench.format_figures(fig)
    cpu_text = bench.format_figures({**fig, "backend": "cpu", "device": "cpu"})
    lines, cpu_lines = text.splitlines(), cpu_text.splitlines()
    assert len(lines) == len(cpu_lines) + 1  # the same figures, then the device
    assert [line.split()[0] for line in lines[:-1]] == [line.split()[0] for line in cpu_lines]
    assert "cuda backend" in lines[0] and lines[-1].startswith("device") and "simulator" in lines[-1].lower()
    with pytest.raises(ValueError, match="--compare-backends"):
        bench.check_arguments(0.06, 1, 0.0, compare=True, compare_backends=True)
    with pytest.raises(ValueError, match=r"--backend = 'gpu' is out of range: allowed cpu or cuda"):
        bench.check_arguments(0.06, 1, 0.0, backend="gpu")


@pytest.mark.xdist_group("cuda_conduit")  # long, and shares no module fixture: a unit of its own (tests/conftest.py)
def test_conduit_copies_the_state_to_the_host_only_when_a_reader_is_due():
    """A tiny straight conduit (D = 0.12 m at dp = 20 mm: about 560 particles, 750 slots) with its
    buffer-zone inflow, outflow and gauge-depth match, 16 steps on both backends through
    Simulation.run with the runner's Recorder (the probes), the gauge match reading its gauge
    early (from step ~11 on) and a checkpoint (a pickle of the simulation) after step 5.

    Copies: the CUDA backend copies the particle state to the host only when something reads it,
    so ``host_copies`` equals the number of steps at which a reader read it (a probe sample, a
    gauge reading, a checkpoint: two readers after the same step share one copy), and no step
    without a reader adds one; ``device_copies`` is the first upload plus one after each read
    that a step follows (the reader may have changed the state; a checkpoint only reads, so it
    sends nothing back). Before this, the hooks copied
    the carried arrays both ways in every step.

    Results: the probe records, the open boundaries' counts and the state after the steps match
    the CPU backend, to the module's 1e-10 (the same reasoning: same formulae and particle order,
    other summation order; the open boundaries' decisions and the new slices' slots are exact,
    which the layout check confirms)."""
    from sphflow.config import FluidConfig
    from sphflow.run.recorder import Recorder
    from sphflow.scenes import StraightPipe

    steps, checkpoint_after = 16, 5
    config = RunConfig(scene=StraightPipe(length=0.12, gauge_distance=0.06, diameter=0.12, froude=3.0),
                       fluid=FluidConfig(sound_speed=35.0), numerics=NumericsConfig(dp=0.02),
                       time=TimeConfig(t_end=0.3, stop_when_steady=False, output_interval=0.0006))
    runs = {}
    for backend in ("cpu", "cuda"):
        c = replace(config, numerics=replace(config.numerics, backend=backend))
        sim, setup = build_simulation(c)
        recorder = Recorder(c, setup)
        controller = setup.facts.gauge_controller
        controller.measure_from = controller.next_sample = 0.0015  # its first reading inside the 16 steps
        reads, copies = [], []

        def recorder_sample(s, reads=reads, sample=recorder.sample):
            reads.append((s.steps, "probes"))
            sample(s)

        def stop(s, reads=reads, copies=copies, controller=controller, readings=[0]):
            if len(controller.samples) > readings[0]:  # the gauge match read its gauge in this step
                readings[0] = len(controller.samples)
                reads.append((s.steps, "gauge"))
            if s.steps == checkpoint_after:
                reads.append((s.steps, "checkpoint"))
                pickle.dumps(s)  # what a checkpoint writes
            copies.append((s.steps, getattr(s, "host_copies", 0)))
            return False

        inflow = setup.facts.inflow
        x_tail = inflow.x_tail
        sim.run(c.time.t_end, sample=recorder_sample, sample_interval=c.time.output_interval, max_steps=steps,
                stop=stop)
        assert round((x_tail + sim.time * inflow.velocity - inflow.x_tail) / inflow.dp) >= 1  # a slice was placed
        runs[backend] = (sim, setup, recorder, reads, copies, controller)

    cpu, cpu_setup, cpu_recorder, cpu_reads, _, cpu_controller = runs["cpu"]
    gpu, gpu_setup, gpu_recorder, reads, copies, controller = runs["cuda"]
    assert gpu.steps == cpu.steps == steps
    assert reads == cpu_reads
    assert len(controller.samples) == len(cpu_controller.samples) >= 1
    read_steps = sorted({k for k, _ in reads})
    assert {"probes", "gauge", "checkpoint"} == {kind for _, kind in reads}
    assert len(read_steps) >= 4 and 0 in read_steps and checkpoint_after in read_steps
    assert gpu.host_copies == len(read_steps)
    # a checkpoint only reads (pickling changes nothing), so it sends nothing back
    assert gpu.device_copies == 1 + len({k for k, kind in reads if kind != "checkpoint" and k < steps})
    for after, copied in copies:
        # after step j: one copy per state read so far (the probes read the state of step k before
        # step k + 1, the gauge match and the checkpoint after step k); none for a step unread
        assert copied == len({k for k, kind in reads if k + (kind == "probes") <= after}), (after, copies, reads)
    assert gpu_setup.facts.inflow.entered == cpu_setup.facts.inflow.entered > 0
    assert gpu_setup.facts.outflow.left_outflow == cpu_setup.facts.outflow.left_outflow > 0
    want, got = cpu_recorder.arrays(), gpu_recorder.arrays()
    assert len(want["time"]) >= 3
    for key, values in want.items():
        finite = np.isfinite(values)
        assert np.array_equal(np.isfinite(got[key]), finite), key
        if finite.any():
            scale = np.abs(values[finite]).max()
            assert np.abs(got[key][finite] - values[finite]).max() <= TOL * max(scale, 1e-300), key
    assert np.array_equal(controller.samples, cpu_controller.samples) or \
        np.allclose(controller.samples, cpu_controller.samples, rtol=TOL, atol=0.0)
    compare_states(cpu, gpu)
