"""The pipe bend of the reference paper's experiment (Kolarevic et al.; the paper's sections 2-3).

A circular conduit of diameter D: a straight reach L_up, a circular arc of radius R through
the deflection angle Theta, a straight reach L_down; horizontal unless ``bottom_slope`` is set.
Supercritical flow enters through the reference paper's buffer zone at the upstream end and leaves at the
downstream end. Defaults are the experiment's: D = 0.15 m, D/R = 1/3, Theta = 45 deg,
L_up = 2 m, L_down = 1.5 m, and the calibration inflow Q = 22.4 l/s at h0 = 0.09 m
(h0/D = 0.6, Fr0 = 2.28). The scene files in studies/scenes/ shorten the reaches to what the
flow needs (see docs/method.md, "Scenes and their defaults").

Probed sections: the gauge at ``gauge_distance`` upstream of the bend start, the bend every
``section_step_deg`` from its start to Theta, and downstream sections 1, 2, 4 D past the bend
end (those that fit before the outflow).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from ..config import ConfigError, RunConfig, check_range
from ..diagnostics.sections import Section
from .base import SceneSetup, check_positive, wall_layers
from .conduit import (ConduitInflow, build_conduit, check_inflow_fields, check_run_length, max_conduit_speed,
                      resolve_inflow)
from .conduit_facts import ConduitFacts
from .pipe_geometry import Centreline


def check_reach(where: str, length, config: RunConfig) -> None:
    support = 2.0 * config.numerics.h
    check_positive(where, length)
    if length < support:
        raise ConfigError(f"{where} = {length!r} m is shorter than the kernel support 2h = {support:.4g} m: "
                          f"allowed >= {support:.4g} m")


@dataclass(frozen=True)
class PipeBend(ConduitInflow):
    name: ClassVar[str] = "pipe_bend"
    dims: ClassVar[int] = 3
    bend_radius: float = 0.45
    """Radius R of the bend centreline [m] (reference paper: D/R = 1/3)."""
    deflection_deg: float = 45.0
    """Deflection angle Theta of the bend [degree], in (0, 180]."""
    upstream_length: float = 2.0
    """Straight reach from the inflow section to the bend start [m]."""
    downstream_length: float = 1.5
    """Straight reach from the bend end to the outflow section [m]."""
    bottom_slope: float = 0.0
    """Invert slope S (drop per metre of centreline), in [0, 0.1]."""
    section_step_deg: float = 2.5
    """Spacing of the bend probe sections [degree]."""

    @property
    def centreline(self) -> Centreline:
        return Centreline(self.upstream_length, self.bend_radius, math.radians(self.deflection_deg),
                          self.downstream_length, self.bottom_slope)

    def validate(self, config: RunConfig) -> None:
        check_inflow_fields(self, config)
        D, R = self.diameter, self.bend_radius
        check_positive("scene.bend_radius", R)
        thickness = wall_layers(config.numerics.coef_h) * config.numerics.dp
        check_range("scene.bend_radius", R, lambda v: v > 0.5 * D + thickness,
                    f"> D/2 + wall thickness = {0.5 * D + thickness:.4g} m (with R <= D/2 the bend would "
                    "intersect itself)", unit="m")
        theta = self.deflection_deg
        check_range("scene.deflection_deg", theta, lambda v: 0.0 < v <= 180.0, "(0, 180] degree")
        check_reach("scene.upstream_length", self.upstream_length, config)
        check_reach("scene.downstream_length", self.downstream_length, config)
        check_range("scene.bottom_slope", self.bottom_slope, lambda v: 0.0 <= v <= 0.1, "[0, 0.1]")
        end = self.upstream_length - 2.0 * config.numerics.h
        check_range("scene.gauge_distance", self.gauge_distance, lambda g: 0.0 <= g < end,
                    f"[0, upstream_length - 2h) = [0, {end:.4g}) m", unit="m")
        check_range("scene.section_step_deg", self.section_step_deg, lambda v: 0.1 <= v <= theta,
                    "[0.1, deflection_deg]")
        check_run_length(self, config)

    def max_flow_speed(self, config: RunConfig) -> float:
        c = self.centreline
        return max_conduit_speed(self, config, self.bottom_slope * (c.s_outflow - c.s_inflow))

    def sections(self, config: RunConfig) -> list[Section]:
        c = self.centreline
        out = [Section(-self.gauge_distance, math.nan, "gauge")]
        count = int(math.floor(self.deflection_deg / self.section_step_deg + 1e-9))
        for k in range(count + 1):
            theta = k * self.section_step_deg
            out.append(Section(self.bend_radius * math.radians(theta), theta, "bend"))
        for multiple in (1.0, 2.0, 4.0):
            s = c.arc_length + multiple * self.diameter
            if s < c.s_outflow - 2.0 * config.numerics.h:
                out.append(Section(s, math.nan, "downstream"))
        return out

    def build(self, config: RunConfig) -> SceneSetup[ConduitFacts]:
        return build_conduit(config, self.centreline, resolve_inflow(self, config), self.sections(config))

    def particle_estimate(self, config: RunConfig):
        """The particles :meth:`build` would make, from the geometry alone (sphflow.scenes.estimate)."""
        from .estimate import conduit_count

        return conduit_count(config, self.centreline, self)
