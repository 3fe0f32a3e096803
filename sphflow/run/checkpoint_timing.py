"""When a running conduit run writes its checkpoint: every so many seconds of wall time."""

from __future__ import annotations

import pickle
import sys
import time as _time
from pathlib import Path

from ..io.checkpoint import write_checkpoint
from ..io.runlog import RunLog
from .run_state import RunState


class Checkpointer:
    """Writes the run's checkpoint every ``every_s`` seconds of wall time (0: never)."""

    def __init__(self, path: Path, rid: str, every_s: float, log: RunLog | None, started: float):
        self.path, self.rid, self.every_s, self.log, self.started = path, rid, every_s, log, started
        self.last = _time.perf_counter()

    def __call__(self, run: RunState) -> None:
        if self.every_s and _time.perf_counter() - self.last >= self.every_s:
            self.write(run)

    def write(self, run: RunState) -> None:
        if not self.every_s:
            return
        sim = run.sim
        run.wall_before = _time.perf_counter() - self.started
        run.log_gauge = self.log.gauge_state() if self.log else (0, False)
        try:
            size = write_checkpoint(self.path, self.rid, run, simulated_time_s=sim.time, steps=sim.steps,
                                    wall_time_s=run.wall_before)
        except (OSError, pickle.PicklingError) as err:  # a lost checkpoint costs a restart, never the run
            print(f"sphflow: checkpoint {self.path} not written ({err})", file=sys.stderr)
        else:
            if self.log:
                self.log.write(f"checkpoint at t = {sim.time:.4f} s, step {sim.steps}: {self.path.name}, "
                               f"{size / 1e6:.1f} MB")
        self.last = _time.perf_counter()
