"""What a built conduit scene (pipe bend, straight pipe) tells the run that simulates it.

The conduit run kind (sphflow.run.conduit) samples the probe, counts what the open boundaries
let in and out, watches the gauge match and writes the inflow's numbers into the run file;
all of it comes from here, built once by sphflow.scenes.conduit.build_conduit.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..diagnostics.sections import Section, SectionProbe
from ..sph.open_boundaries import BufferInflow, PlaneOutflow
from .gauge_matching import GaugeDepthController
from .pipe_geometry import Centreline
from .steady_watch import SteadyWatch


@dataclass(frozen=True)
class ConduitFacts:
    """A built conduit: its geometry, inflow state, open boundaries and probes."""

    centreline: Centreline
    """The pipe's centreline, from the inflow to the outflow section."""
    diameter: float
    """Pipe diameter D [m]."""
    h0: float
    """Nominal inflow depth at the gauge [m]."""
    discharge: float
    """Prescribed discharge Q [m3/s], from Fr0 = Q / sqrt(g D h0^4)."""
    mean_velocity: float
    """Uniform-flow velocity V0 = Q / A(h0) [m/s]."""
    buffer_velocity: float
    """Speed of the buffer column at the start [m/s] (the gauge match may change it)."""
    buffer_rows: int
    """Rows of the buffer column at the start."""
    buffer_offset: float
    """delta_z: gap between the first wall layer and the buffer column [m]."""
    particles_per_buffer_slice: int
    """Particles in one slice of the buffer column at the start."""
    wall_particles: int
    """Wall particles of the pipe."""
    inflow: BufferInflow
    """The buffer-zone inflow (a post-step hook; counts the particles that entered)."""
    outflow: PlaneOutflow
    """The outflow plane (a post-step hook; counts the particles that left)."""
    probe: SectionProbe
    """The cross-section probe over ``sections``."""
    sections: list[Section]
    """The probed sections: the gauge, then the bend or upstream sections, then downstream ones."""
    gauge_controller: GaugeDepthController | None = None
    """The gauge-depth match (a post-step hook), None when the column is fixed."""
    filled_to_outflow: bool = False
    """The run starts with the whole conduit filled (scene.prefill_extent = 'conduit')."""
    steady_window: float = 0.0
    """Length of one steady window [s] (time.steady_window)."""

    @property
    def watch(self) -> SteadyWatch:
        """The sections whose steadiness counts, with the carry and transit times at V0."""
        return SteadyWatch(self.centreline, self.sections, self.mean_velocity, self.filled_to_outflow,
                           self.steady_window)


__all__ = ["ConduitFacts"]
