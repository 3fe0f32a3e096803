"""Fill numba's on-disk cache with the kernels the suite calls, before its workers start.

Run by tests/conftest.py in the pytest-xdist controller (``python tests/warm_numba_cache.py``),
so that the kernels compile once in one process and both workers, and the CLI subprocesses
the tests start, load them: numba's cache is safe to read from several processes, but two
processes saving two signatures of one kernel at the same moment can both pick the same data
file name (numba.core.caching.IndexDataCacheFile.save), and one index would then name the other's
code. A few steps of each kind of scene the tests build, with and without the options that add
kernels or signatures (XSPH, tensile correction, the gather pair loop), cover them.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from sphflow.api import build_simulation  # noqa: E402
from sphflow.config import FluidConfig, NumericsConfig, RunConfig, TimeConfig  # noqa: E402
from sphflow.scenes import DamBreak2D, HydrostaticTank, PipeBend  # noqa: E402
from test_pair_loop import OPTIONS, compare_loops  # noqa: E402


def main() -> None:
    bend = PipeBend(upstream_length=0.3, downstream_length=0.2, gauge_distance=0.1, h0_over_D=0.6, froude=3.0)
    time = TimeConfig(t_end=0.1, stop_when_steady=False)
    configs = [
        RunConfig(scene=bend, fluid=FluidConfig(sound_speed=35.0), numerics=NumericsConfig(dp=0.02), time=time),
        RunConfig(scene=bend, fluid=FluidConfig(sound_speed=35.0), numerics=NumericsConfig(dp=0.02, **OPTIONS),
                  time=time),
        RunConfig(scene=DamBreak2D(), numerics=NumericsConfig(dp=0.146 / 10), time=time),
        RunConfig(scene=DamBreak2D(), numerics=NumericsConfig(dp=0.146 / 10, **OPTIONS), time=time),
        RunConfig(scene=HydrostaticTank(dims=3), numerics=NumericsConfig(dp=0.02, alpha=0.1), time=time),
    ]
    for config in configs:
        sim, _ = build_simulation(config)
        for _ in range(3):
            sim.step()
        compare_loops(sim)


if __name__ == "__main__":
    main()
