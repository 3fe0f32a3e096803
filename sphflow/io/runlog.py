"""The log of one run: what a user follows with ``tail -f`` while a long run is under way.

A run of the reference paper's spacing takes an hour or more, and in a sweep its only trace before the
netCDF file is this log (``results/<study>/logs/<run_id>.log``). It is appended line by line,
each line stamped with the UTC time and flushed at once, so that a run killed mid-way leaves
its story up to the kill:

- a start line: run id, particles, spacing, t_end, numba threads (and a "resumed" line each
  time the run goes on from a checkpoint, see sphflow.io.checkpoint);
- a progress line at most every ``every_s`` seconds of wall time: simulated time, steps, speed,
  and an upper bound of the time left (the run may stop earlier, when steady);
- each measurement and decision of the gauge-depth match, as it happens;
- the summary, as indented JSON after a ``--- summary`` line (:func:`read_summaries`).

Retries append to the same file, so that the record of an earlier attempt survives.
"""

from __future__ import annotations

import json
import math
import time
from datetime import datetime, timezone
from pathlib import Path

#: Wall seconds between progress lines: often enough to see a run move, rare enough that a
#: day-long run leaves a log of a few thousand lines.
PROGRESS_EVERY_S = 60.0

SUMMARY_MARK = "--- summary of run "


def format_duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    seconds = int(round(seconds))
    return f"{seconds // 3600}:{seconds % 3600 // 60:02d}:{seconds % 60:02d}"


class RunLog:
    """Appends the log lines of one run to ``path`` (see the module docstring)."""

    def __init__(self, path, every_s: float = PROGRESS_EVERY_S, clock=time.perf_counter):
        self.path = Path(path)
        self.every_s = every_s
        self.clock = clock
        self.started = clock()
        self.last_progress = self.started
        self.gauge_entries = 0
        self.gauge_outcome_written = False

    def write(self, text: str) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        stamp = datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
        with open(self.path, "a") as log:
            for line in text.splitlines():
                log.write(f"{stamp}  {line}\n")

    def start(self, run_id: str, sim, dp: float, t_end: float, threads: int) -> None:
        state = sim.state
        self.write(f"run {run_id} started: {state.n_active} particles ({state.n_total} slots), "
                   f"dp = {dp:g} m, t_end = {t_end:g} s, {threads} numba threads")

    def resumed(self, run_id: str, sim, checkpoint, t_end: float, threads: int, wall_before: float,
                gauge_entries: int = 0, gauge_outcome_written: bool = False) -> None:
        """A start line for a run resumed from ``checkpoint``; what the log held before is kept."""
        self.started = self.clock() - wall_before
        self.last_progress = self.clock()
        self.gauge_entries, self.gauge_outcome_written = gauge_entries, gauge_outcome_written
        self.write(f"run {run_id} resumed from {checkpoint} at t = {sim.time:.4f}/{t_end:g} s after "
                   f"{sim.steps} steps and {format_duration(wall_before)} of wall time: "
                   f"{sim.state.n_active} particles, {threads} numba threads")

    def gauge_state(self) -> tuple[int, bool]:
        """What of the gauge match is logged already (kept in a checkpoint, see :meth:`resumed`)."""
        return self.gauge_entries, self.gauge_outcome_written

    def update(self, sim, t_end: float, controller=None) -> None:
        """Called after every step; writes only what is due."""
        if controller is not None:
            self._gauge(controller)
        now = self.clock()
        if now - self.last_progress < self.every_s:
            return
        self.last_progress = now
        self.write(progress_line(sim, t_end, now - self.started))

    def _gauge(self, controller) -> None:
        new = controller.history[self.gauge_entries:]
        for entry in new:
            self.write(f"gauge match at t = {entry['time_s']:.3f} s: column of {entry['particles_per_slice']} "
                       f"particles per slice gives gauge depth {entry['gauge_depth_m']:.4f} m "
                       f"(std {entry['gauge_depth_std_m']:.4f} m; target h0 = {controller.h0:.4f} m)")
        if new and not controller.done:  # the reading missed h0 and the column was changed
            self.write(f"gauge match: column changed to {controller.column.particles} particles per slice "
                       f"(correction {controller.corrections} of at most {controller.max_corrections}); the next "
                       f"reading ends at t = {controller.next_reading_s:.3f} s")
        self.gauge_entries = len(controller.history)
        if controller.done and not self.gauge_outcome_written:
            self.gauge_outcome_written = True
            self.write(f"gauge match {controller.outcome}; column of {controller.column.particles} particles "
                       f"per slice after {controller.corrections} corrections")

    def finish(self, summary: dict, flow_class: str) -> None:
        reason = f" ({summary['failure_reason']})" if summary.get("failure_reason") else ""
        self.write(f"run {summary['run_id']} ended: {flow_class}{reason} after {summary['steps']} steps, "
                   f"t = {summary['simulated_time_s']:.3f} s, wall {format_duration(summary['wall_time_s'])}")
        with open(self.path, "a") as log:
            log.write(SUMMARY_MARK + f"{summary['run_id']}\n")
            log.write(json.dumps(summary, indent=2, default=str) + "\n")


def progress_line(sim, t_end: float, elapsed: float) -> str:
    rate = sim.steps / elapsed if elapsed > 0 else 0.0
    left = elapsed * (t_end - sim.time) / sim.time if sim.time > 0 else math.inf
    return (f"t = {sim.time:.3f}/{t_end:g} s, {sim.steps} steps, {rate:.1f} steps/s, "
            f"{sim.particle_steps / elapsed / 1e6 if elapsed > 0 else 0.0:.2f}M particle-steps/s, "
            f"wall {format_duration(elapsed)}, at most {format_duration(max(left, 0.0))} left "
            f"(the run stops earlier when steady)")


def read_summaries(path) -> list[dict]:
    """Every summary in a run log, oldest first (a retried run has one per attempt)."""
    text = Path(path).read_text()
    summaries = []
    for block in text.split(SUMMARY_MARK)[1:]:
        _, _, body = block.partition("\n")
        decoder = json.JSONDecoder()
        summary, _ = decoder.raw_decode(body)
        summaries.append(summary)
    return summaries


__all__ = ["RunLog", "PROGRESS_EVERY_S", "read_summaries", "progress_line", "format_duration"]
