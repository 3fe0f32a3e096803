"""A conduit run as it stands at the end of a time step: what its checkpoint holds."""

from __future__ import annotations

from dataclasses import dataclass, field

from ..scenes.base import SceneSetup
from ..scenes.conduit_facts import ConduitFacts
from ..scenes.gauge_matching import GaugeDepthController
from ..sph.simulation import Simulation
from .recorder import Recorder
from .snapshots import SnapshotWriter


@dataclass
class RunState:
    """A run as it stands at the end of a time step: what a checkpoint holds (sphflow.io.checkpoint).

    The simulation carries the particles, counters and next sample time; the set-up its open
    boundaries and gauge controller (also hooked into the simulation: one object graph, so
    one pickle keeps them shared); the recorder its samples and steady-state detector.
    """

    sim: Simulation
    setup: SceneSetup[ConduitFacts]
    recorder: Recorder
    snapshots: SnapshotWriter | None = None
    gauge_cache_key: str = ""
    gauge_cached: dict | None = None
    """The gauge-cache entry the run started from (None: it found its column itself)."""
    resumed_at: list = field(default_factory=list)
    """Simulated times [s] at which the run went on from a checkpoint."""
    wall_before: float = 0.0
    """Wall time [s] of the work kept, up to the checkpoint."""
    log_gauge: tuple = (0, False)
    """How much of the gauge match the log holds already (RunLog.gauge_state)."""

    @property
    def controller(self) -> GaugeDepthController | None:
        return self.setup.facts.gauge_controller
