"""A straight circular conduit with the buffer-zone inflow: the uniform-flow check.

Supercritical uniform flow in a horizontal frictionless pipe has no reason to change along it,
so after spin-up the depth at the gauge must stay h0 and the discharge Q. The gauge sits
``gauge_distance`` upstream of the outflow section.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from ..config import RunConfig, check_range
from ..diagnostics.sections import Section
from .base import SceneSetup
from .conduit import (ConduitInflow, build_conduit, check_inflow_fields, check_run_length, max_conduit_speed,
                      resolve_inflow)
from .conduit_facts import ConduitFacts
from .pipe_bend import check_reach
from .pipe_geometry import Centreline


@dataclass(frozen=True)
class StraightPipe(ConduitInflow):
    name: ClassVar[str] = "straight_pipe"
    dims: ClassVar[int] = 3
    length: float = 1.0
    """Length from the inflow to the outflow section [m]."""

    @property
    def centreline(self) -> Centreline:
        # No bend: the whole pipe is the "upstream reach" ending at s = 0.
        return Centreline(self.length, 1.0, 0.0, 0.0)

    def validate(self, config: RunConfig) -> None:
        check_inflow_fields(self, config)
        check_reach("scene.length", self.length, config)
        end = self.length - 2.0 * config.numerics.h
        check_range("scene.gauge_distance", self.gauge_distance, lambda g: 0.0 <= g < end,
                    f"[0, length - 2h) = [0, {end:.4g}) m", unit="m")
        check_run_length(self, config)

    def max_flow_speed(self, config: RunConfig) -> float:
        return max_conduit_speed(self, config, 0.0)

    def sections(self, config: RunConfig) -> list[Section]:
        mid = -0.5 * self.length
        return [Section(mid, math.nan, "upstream"), Section(-self.gauge_distance, math.nan, "gauge")]

    def build(self, config: RunConfig) -> SceneSetup[ConduitFacts]:
        return build_conduit(config, self.centreline, resolve_inflow(self, config), self.sections(config))

    def particle_estimate(self, config: RunConfig):
        """The particles :meth:`build` would make, from the geometry alone (sphflow.scenes.estimate)."""
        from .estimate import conduit_count

        return conduit_count(config, self.centreline, self)
