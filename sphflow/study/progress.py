"""One progress line over the runs of a sweep: done, running, failed, skipped and an ETA.

Studies run for hours; the line says how far along they are without flooding a log. On a
terminal it is rewritten in place (carriage return); anywhere else (a file, CI, a batch job's
output) a new line is printed only when the counts change. Messages that must stay visible
(a failed run, the summary) are printed on their own lines through :meth:`Progress.note`.

The ETA is the throughput so far (finished runs per wall-clock second, which already accounts
for runs executing in parallel) applied to the runs still to go; an adaptive search adds runs
as it goes, so its ETA covers only the runs known now.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

from ..diagnostics.classify import UNSTABLE
from ..io.runlog import format_duration


class Progress:
    """Counts of a sweep's runs and the line that shows them."""

    def __init__(self, name: str, stream: TextIO | None = None, tty: bool | None = None,
                 clock=time.monotonic):
        self.name = name
        self.stream = stream if stream is not None else sys.stderr
        self.tty = self.stream.isatty() if tty is None else tty
        self.clock = clock
        self.started = clock()
        self.total = 0
        self.done = 0
        self.failed = 0
        self.skipped = 0
        self.elsewhere = 0
        self.unstable = 0
        self.running = 0
        self.searches = 0
        self._last = ""
        self._width = 0

    # ------------------------------------------------------------------ counting

    def add(self, runs: int = 1) -> None:
        """Runs that will be executed (not skipped)."""
        self.total += runs

    def finished(self, state: str, flow_class: int | None = None) -> None:
        if state == "failed":
            self.failed += 1
        elif state == "skipped":
            self.total -= 1
            self.skipped += 1
        elif state == "elsewhere":  # another process computes it: neither done nor to go here
            self.total -= 1
            self.elsewhere += 1
        else:
            self.done += 1
            self.unstable += flow_class == UNSTABLE

    def skip(self, runs: int = 1) -> None:
        self.skipped += runs

    @property
    def remaining(self) -> int:
        return self.total - self.done - self.failed

    def eta(self) -> float | None:
        finished = self.done + self.failed
        if finished == 0 or self.remaining <= 0:
            return None if self.remaining > 0 else 0.0
        return (self.clock() - self.started) / finished * self.remaining

    # ------------------------------------------------------------------ showing

    def line(self) -> str:
        parts = [f"done {self.done}/{self.total}"]
        if self.unstable:
            parts[0] += f" ({self.unstable} unstable)"
        parts += [f"running {self.running}", f"failed {self.failed}", f"skipped {self.skipped}"]
        if self.elsewhere:
            parts.append(f"in progress elsewhere {self.elsewhere}")
        if self.searches:
            parts.append(f"onset searches open {self.searches}")
        eta = self.eta()
        parts.append(f"ETA {format_duration(eta)}" if eta is not None else "ETA ?")
        return f"{self.name}: " + ", ".join(parts)

    def show(self) -> None:
        text = self.line()
        if self.tty:
            pad = max(0, self._width - len(text))
            self.stream.write("\r" + text + " " * pad)
            self._width = len(text)
            self.stream.flush()
        elif _without_eta(text) != _without_eta(self._last):
            self.stream.write(text + "\n")
            self.stream.flush()
        self._last = text

    def note(self, message: str) -> None:
        """A line that stays: clears the progress line on a terminal first."""
        if self.tty and self._width:
            self.stream.write("\r" + " " * self._width + "\r")
            self._width = 0
        self.stream.write(message + "\n")
        self.stream.flush()
        if self.tty and self._last:
            self.show()

    def close(self) -> None:
        if self.tty and self._width:
            self.stream.write("\n")
            self.stream.flush()
            self._width = 0


def _without_eta(text: str) -> str:
    return text.rpartition(", ETA")[0]


__all__ = ["Progress"]
