"""Which sections a conduit run's steadiness is judged on, and the times that follow from where they lie.

A conduit run is steady when the surface elevations at the watched sections (the gauge and the
bend sections) and the gauge depth have stopped changing (sphflow.diagnostics.steady; docs/method.md). From where the
watched sections lie follow two times. The scene check (the shortest t_end that can become
steady), the gauge-depth match (how long to wait after a change), the run's recorder and the
steady-window replay of a run file all take them from here:

- the carry time: how long a change of the inflow takes to be carried past the farthest
  watched section; for that long after the gauge match's last change no window counts as
  steady;
- the earliest stop: no sooner than TRANSITS_BEFORE_STEADY transits of the whole domain, since
  the probes can look steady while the front is still on its way to the outflow. A conduit
  that starts filled to its outflow (``prefill_extent = 'conduit'``) has no front, but its
  whole length starts in a state the inflow did not make: it may stop once the inflow's state
  has been carried past the farthest probed section (the downstream sections too, whose
  energy heads give the bend loss xi; the watched sections alone left the downstream start in
  the steady window and moved xi by more than its noise at 10 mm) and two steady windows have
  followed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..diagnostics.sections import Section
from .pipe_geometry import Centreline

#: The section kinds whose steadiness counts.
WATCHED_KINDS = ("gauge", "bend")

#: A conduit run may stop as steady no sooner than this many transits of its whole domain.
TRANSITS_BEFORE_STEADY = 1.5


@dataclass(frozen=True)
class SteadyWatch:
    """The watched sections of a conduit and the carry and transit times at ``velocity``."""

    centreline: Centreline
    sections: Sequence[Section]
    velocity: float
    """Mean inflow velocity Q / A(h0) [m/s] that carries a change downstream."""
    filled_to_outflow: bool = False
    """The run starts with the whole conduit filled (no front to carry to the outflow)."""
    steady_window: float = 0.0
    """Length of one steady window [s] (time.steady_window); counts only with filled_to_outflow."""

    @property
    def watched(self) -> np.ndarray:
        """Indices of the watched sections among ``sections``."""
        return np.flatnonzero(np.isin([sec.kind for sec in self.sections], WATCHED_KINDS))

    @property
    def last_watched_s(self) -> float:
        """Arc length of the farthest watched section [m from the bend start]."""
        return max(self.sections[k].s for k in self.watched)

    @property
    def carry_time(self) -> float:
        """Time [s] for a change at the inflow section to reach the farthest watched section."""
        return (self.last_watched_s - self.centreline.s_inflow) / self.velocity

    @property
    def flush_time(self) -> float:
        """Time [s] for the inflow's state to reach the farthest probed section of any kind."""
        return (max(sec.s for sec in self.sections) - self.centreline.s_inflow) / self.velocity

    @property
    def domain_length(self) -> float:
        """Centreline length from the inflow to the outflow section [m]."""
        return self.centreline.s_outflow - self.centreline.s_inflow

    @property
    def transit_time(self) -> float:
        """Time [s] for the flow to cross the whole domain once."""
        return self.domain_length / self.velocity

    @property
    def transits_before_steady(self) -> float:
        """TRANSITS_BEFORE_STEADY transits of the whole domain [s]: no run stops as steady sooner."""
        return TRANSITS_BEFORE_STEADY * self.transit_time

    @property
    def start_cleared(self) -> float:
        """Time [s] after which the start no longer holds a run back: TRANSITS_BEFORE_STEADY
        transits, or, filled to the outflow, the flush time and two steady windows."""
        if self.filled_to_outflow:
            return self.flush_time + 2.0 * self.steady_window
        return self.transits_before_steady

    def earliest_stop(self, min_time: float) -> float:
        """The earliest simulated time [s] at which a run may stop as steady (time.min_time at least)."""
        return max(min_time, self.start_cleared)


def steady_watch_of(scene, config, centreline: Centreline, sections: Sequence[Section],
                    velocity: float) -> SteadyWatch:
    """The SteadyWatch of a conduit scene's configuration: filled to the outflow at the start or not."""
    filled = is_filled_to_outflow(getattr(scene, "prefill", False), getattr(scene, "prefill_extent", "upstream"))
    return SteadyWatch(centreline, sections, velocity, filled, config.time.steady_window)


def is_filled_to_outflow(prefill, prefill_extent: str) -> bool:
    """Whether a conduit with these start options holds water from the inflow to the outflow at t = 0."""
    return prefill is True and prefill_extent == "conduit"


__all__ = ["WATCHED_KINDS", "TRANSITS_BEFORE_STEADY", "SteadyWatch", "is_filled_to_outflow", "steady_watch_of"]
