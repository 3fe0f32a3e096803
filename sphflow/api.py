"""The Python entry points: validate a configuration, build its scene, get a Simulation."""

from __future__ import annotations

from .config import RunConfig, validate
from .scenes.base import SceneSetup
from .sph.simulation import Simulation


def build_simulation(config: RunConfig, allow_unsafe=()) -> tuple[Simulation, SceneSetup]:
    """Validate ``config`` (raising ConfigError before any compute), build the scene, wrap it.

    ``allow_unsafe`` is passed to :func:`sphflow.config.validate`.
    """
    validate(config, allow_unsafe=allow_unsafe)
    setup = config.scene.build(config)
    sim = Simulation(setup.state, setup.domain_lo, setup.domain_hi, setup.dims, config.fluid, config.numerics)
    sim.post_step.extend(setup.hooks)
    return sim, setup
