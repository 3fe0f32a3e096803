"""The Python entry points: validate a configuration, build its scene, get a Simulation."""

from __future__ import annotations

from .config import RunConfig, check_backend, validate
from .scenes.base import SceneSetup
from .sph.backend import new_simulation
from .sph.simulation import Simulation


def build_simulation(config: RunConfig, allow_unsafe=()) -> tuple[Simulation, SceneSetup]:
    """Validate ``config`` (raising ConfigError before any compute), build the scene, wrap it.

    ``numerics.backend`` picks the Simulation's backend (cpu, cuda); a machine that cannot run
    it gets a ConfigError before the scene is built. ``allow_unsafe`` is passed to :func:`sphflow.config.validate`.
    """
    validate(config, allow_unsafe=allow_unsafe)
    check_backend(config.numerics)  # no CUDA here: the error comes before the scene is built
    setup = config.scene.build(config)
    sim = new_simulation(setup.state, setup.domain_lo, setup.domain_hi, setup.dims, config.fluid, config.numerics)
    sim.post_step.extend(setup.hooks)
    return sim, setup
