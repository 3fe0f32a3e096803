"""Fill numba's on-disk cache with the kernels the suite calls, before any test uses one.

Started by tests/conftest.py in the pytest-xdist controller (``python tests/warm_numba_cache.py``)
as the session starts; the workers run the tests that need no kernel beside it, and wait for its
end before any other. So the kernels compile once in one process and both workers, and the CLI
subprocesses the tests start, load them: numba's cache is safe to read from several processes, but two
processes saving two signatures of one kernel at the same moment can both pick the same data
file name (numba.core.caching.IndexDataCacheFile.save), and one index would then name the other's
code. A few steps of each kind of scene the tests build cover them, with each combination of the
options that change a pair loop's argument types (the tensile correction's factor and XSPH's
arrays are None when off, so each of the four on/off pairs is a signature of its own; so is the
artificial viscosity, None at alpha = 0, which doubles them), both pair loops, a Shepard filter
step, a conduit run long enough to place an inflow slice, and its section probe.

To see what a session still compiles in a worker, run the suite once with a fresh
NUMBA_CACHE_DIR after this script and look for new ``*.nbi`` files there.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from sphflow.api import build_simulation  # noqa: E402
from sphflow.config import FluidConfig, NumericsConfig, RunConfig, TimeConfig  # noqa: E402
from sphflow.scenes import DamBreak2D, HydrostaticTank, PipeBend  # noqa: E402
from sphflow.sph.eos import tait_pressure  # noqa: E402
from sphflow.sph.kernels import grad_factor, kernel_sigma, kernel_value  # noqa: E402
from test_pair_loop import OPTIONS, compare_loops  # noqa: E402

#: Each on/off combination of the two options that change the pair loops' signatures.
OPTION_SETS = [{}, OPTIONS, {"tensile_correction": True}, {"xsph_epsilon": 0.5}]


def main() -> None:
    bend = PipeBend(upstream_length=0.3, downstream_length=0.2, gauge_distance=0.1, h0_over_D=0.6, froude=3.0)
    time = TimeConfig(t_end=0.1, stop_when_steady=False)
    configs = [
        RunConfig(scene=bend, fluid=FluidConfig(sound_speed=35.0), numerics=NumericsConfig(dp=0.02), time=time),
        RunConfig(scene=bend, fluid=FluidConfig(sound_speed=35.0), numerics=NumericsConfig(dp=0.02, **OPTIONS),
                  time=time),
        *(RunConfig(scene=DamBreak2D(), numerics=NumericsConfig(dp=0.146 / 10, shepard_every=2, alpha=alpha, **options),
                    time=time)
          for options in OPTION_SETS for alpha in (0.1, 0.0)),
        RunConfig(scene=HydrostaticTank(dims=3), numerics=NumericsConfig(dp=0.02, alpha=0.1), time=time),
    ]
    for config in configs:
        sim, setup = build_simulation(config)
        inflow = getattr(setup.facts, "inflow", None)
        for _ in range(3):
            sim.step()
        # the inflow places its first new slice once the buffer has moved one dp
        while inflow is not None and sim.time * inflow.velocity < 1.5 * inflow.dp and sim.steps < 500:
            sim.step()
        compare_loops(sim)
        probe = getattr(setup.facts, "probe", None)
        if probe is not None:
            probe.sample(sim.state)  # the section probe's colour function (sphflow.diagnostics.sections)
    fluid = FluidConfig()
    tait_pressure(np.full(4, fluid.rho0), fluid.rho0, fluid.tait_b, fluid.gamma)  # on arrays, as the checks call it
    sigma = kernel_sigma(0.01, 2)
    kernel_value(0.005, 100.0, sigma), grad_factor(0.005, 100.0, sigma)  # scalars from Python, as test_kernels


if __name__ == "__main__":
    main()
