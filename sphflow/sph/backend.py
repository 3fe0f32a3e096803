"""The Simulation that runs a configuration's steps: numerics.backend = "cpu" or "cuda".

The choice is made here, above both classes, because the CUDA backend is built on the CPU
orchestrator (:class:`.cuda_backend.CudaSimulation` subclasses :class:`.simulation.Simulation`
and shares its failure type): were the orchestrator to pick its own subclass, the two modules
would import each other.
"""

from __future__ import annotations

from ..config import FluidConfig, NumericsConfig, check_backend
from .simulation import Simulation
from .state import ParticleState


def new_simulation(state: ParticleState, lo, hi, dims: int, fluid: FluidConfig, numerics: NumericsConfig,
                   pair_loop: str = "symmetric") -> Simulation:
    """A :class:`.simulation.Simulation` of ``state``, or, for ``numerics.backend == "cuda"``, a
    :class:`.cuda_backend.CudaSimulation` (same interface, always the gather loop; a ConfigError
    if this machine cannot run it, before numba-cuda is imported)."""
    if numerics.backend == "cuda":
        check_backend(numerics)
        from .cuda_backend import CudaSimulation

        return CudaSimulation(state, lo, hi, dims, fluid, numerics)
    return Simulation(state, lo, hi, dims, fluid, numerics, pair_loop=pair_loop)


__all__ = ["new_simulation"]
