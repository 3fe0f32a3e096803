"""The probe record of a conduit run: its samples every output interval, and when it is steady."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..config import RunConfig
from ..diagnostics.steady import SteadyDetector
from ..scenes.base import SceneSetup
from ..scenes.conduit_facts import ConduitFacts
from ..sph.simulation import NumericalFailure
from ..sph.state import FLUID

#: A fluid speed above this multiple of the scene's energy bound is a blow-up.
SPEED_BLOWUP_FACTOR = 5.0


@dataclass
class Recorder:
    """Samples a conduit run's probes every output interval and watches for steadiness."""

    config: RunConfig
    setup: SceneSetup[ConduitFacts]
    samples: dict = field(default_factory=lambda: {k: [] for k in (
        "time", "surface_elevation", "crown_wetted", "gauge_depth", "inflow_discharge", "outflow_discharge",
        "specific_energy", "active_particles", "leaked_particles", "max_density_deviation", "dry_arc_dp")})
    initial_fluid: int = 0
    gauge_discharge: list = field(default_factory=list)
    """Discharge through the gauge section (velocity-weighted, unlike the quantised crossing
    counts of inflow_discharge); its steady mean is the achieved discharge."""

    def __post_init__(self):
        facts = self.setup.facts
        self.probe = facts.probe
        self.sections = facts.sections
        self.kinds = np.array([sec.kind for sec in self.sections])
        self.theta = np.array([sec.theta_deg for sec in self.sections], dtype=np.float64)
        self.s = np.array([sec.s for sec in self.sections], dtype=np.float64)
        self.gauge = int(np.flatnonzero(self.kinds == "gauge")[0])
        t, dp = self.config.time, self.config.numerics.dp
        window = max(1, int(round(t.steady_window / t.output_interval)))
        watch = facts.watch
        self.earliest_stop = watch.earliest_stop(t.min_time)
        min_samples = int(math.ceil(self.earliest_stop / t.output_interval)) + 1
        self.watched = watch.watched
        self.detector = SteadyDetector(window, t.steady_tolerance_dp * dp, min_samples, t.steady_noise_z)
        self.window = window
        self.speed_limit = SPEED_BLOWUP_FACTOR * self.config.scene.max_flow_speed(self.config)
        self.particle_volume = dp**3
        self._last = (0.0, 0, 0)
        # While the gauge-depth match may still change the inflow, and until its last change
        # has been carried past the farthest watched section, no window counts as steady.
        self.controller = facts.gauge_controller
        self.carry_time = watch.carry_time

    def sample(self, sim) -> None:
        state, facts = sim.state, self.setup.facts
        probe = self.probe.sample(state)
        n = state.n_active
        fluid = state.kind[:n] == FLUID
        rho = state.rho[:n][fluid]
        speed2 = state.vx[:n][fluid] ** 2 + state.vy[:n][fluid] ** 2 + state.vz[:n][fluid] ** 2
        entered, left = facts.inflow.entered, facts.outflow.left_outflow
        t_last, entered_last, left_last = self._last
        dt = sim.time - t_last
        rec = self.samples
        rec["time"].append(sim.time)
        rec["surface_elevation"].append(probe["surface_elevation"])
        rec["crown_wetted"].append(probe["crown_wetted"])
        rec["gauge_depth"].append(probe["depth"][self.gauge])
        self.gauge_discharge.append(probe["discharge"][self.gauge])
        rec["specific_energy"].append(probe["specific_energy"])
        rec["dry_arc_dp"].append(probe["dry_arc_dp"])
        vol = self.particle_volume
        rec["inflow_discharge"].append((entered - entered_last) * vol / dt if dt > 0 else math.nan)
        rec["outflow_discharge"].append((left - left_last) * vol / dt if dt > 0 else math.nan)
        rec["active_particles"].append(float(np.count_nonzero(fluid)))
        rec["leaked_particles"].append(float(self.leaked(sim)))
        rho0 = self.config.fluid.rho0
        rec["max_density_deviation"].append(float(np.max(np.abs(rho / rho0 - 1.0))) if rho.size else math.nan)
        self._last = (sim.time, entered, left)
        if speed2.size and not float(np.max(speed2)) <= self.speed_limit**2:  # also catches NaN
            raise NumericalFailure(f"velocity blow-up at t = {sim.time:.4g} s: max fluid speed "
                                   f"{math.sqrt(float(np.max(speed2))):.3g} m/s > {self.speed_limit:.3g} m/s")
        c = self.controller
        if c is not None and (not c.done or sim.time < c.last_change + self.carry_time):
            self.detector.restart()
        signal = np.concatenate([probe["surface_elevation"][self.watched].ravel(), [probe["depth"][self.gauge]]])
        self.detector.add(signal)

    def leaked(self, sim) -> int:
        return sim.lost_left_domain + sim.lost_bad_density + self.probe.leaked(sim.state)

    def should_stop(self, sim) -> bool:
        t = self.config.time
        if t.stop_when_steady and self.detector.steady_at is not None and sim.time >= self.earliest_stop:
            return True
        # Leaks are counted at the samples only: locating every fluid particle each step would
        # cost more than the step itself on small scenes.
        leaked = self.samples["leaked_particles"]
        entered = max(self.setup.facts.inflow.entered + self.initial_fluid, 1)
        return bool(leaked) and leaked[-1] > 0.05 * entered  # hopeless; classify() will call it unstable

    def arrays(self) -> dict[str, np.ndarray]:
        out = {}
        n_sec = len(self.sections)
        shapes = {"surface_elevation": (0, n_sec, 2), "crown_wetted": (0, n_sec), "specific_energy": (0, n_sec),
                  "dry_arc_dp": (0, n_sec)}
        for key, values in self.samples.items():
            out[key] = np.asarray(values, dtype=np.float64) if values else np.zeros(shapes.get(key, (0,)))
        return out
