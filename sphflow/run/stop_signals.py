"""SIGTERM and SIGINT during a run: end the step under way, checkpoint, then stop."""

from __future__ import annotations

import signal
import threading


class StopSignals:
    """SIGTERM or SIGINT during a run: finish the step under way, checkpoint, then stop.

    A batch scheduler sends SIGTERM before it kills a job at its time limit (SLURM then waits
    KillWait, 30 s by default, before SIGKILL), and Ctrl-C sends SIGINT. Either way the run
    ends its step (a fraction of a second), writes its checkpoint and raises
    KeyboardInterrupt, so that running it again loses nothing. A second signal stops at once.
    Only in the main thread: in a dask worker's thread the signals are the worker's business,
    and the periodic checkpoints cover it. A signal the process ignores (SIGINT in a
    background job) stays ignored.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.received = ""
        self.saved = {}

    def _handle(self, signum, frame) -> None:
        if self.received:
            raise KeyboardInterrupt(f"{self.received}, then {signal.Signals(signum).name}: stopped at once")
        self.received = signal.Signals(signum).name

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                previous = signal.getsignal(sig)
                if previous is not signal.SIG_IGN:
                    self.saved[sig] = previous
                    signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for sig, previous in self.saved.items():
            signal.signal(sig, previous)
