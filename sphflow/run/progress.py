"""The progress line of ``sphflow run`` on stderr."""

from __future__ import annotations

import time as _time
from typing import Callable

from ..io.runlog import progress_line


def progress_printer(stream, t_end: float) -> Callable:
    """A stop callback that prints the progress line at most once a second (and at t_end),
    in place on a terminal, a line each elsewhere."""
    started = _time.perf_counter()
    last = [0.0]
    end = "\r" if stream.isatty() else "\n"

    def show(sim) -> None:
        now = _time.perf_counter()
        if now - last[0] < 1.0 and sim.time < t_end:
            return
        last[0] = now
        print(f"  {progress_line(sim, t_end, now - started)}", end=end, file=stream, flush=True)

    return show
