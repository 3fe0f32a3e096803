"""One run computed once: a lock file beside the run file while the run is computed.

Two sweeps of the same results folder (two terminals, two batch jobs, a sweep and a ``sphflow
run``) used to compute the same run side by side, interleave its log and, the slower one
last, replace a complete run file. Now whoever computes a run first creates
``<run_id>.lock`` beside ``<run_id>.nc``, atomically (``O_CREAT | O_EXCL``: of two processes
that try at once exactly one succeeds), and writes into it its host, pid, the process's start
time and when it took the lock. Everyone else finds it and leaves the run alone: a sweep skips
it and reports it "in progress elsewhere", ``sphflow run`` refuses with who holds it.

The lock goes when the run ends, however it ends: returned, raised, Ctrl-C, or SIGTERM (which a
:class:`RunLock` used in the main thread turns into KeyboardInterrupt while it is held, unless
the run installs its own handler, as sphflow.run.stop_signals does). A process killed outright (SIGKILL,
a power cut) leaves its lock behind: a lock whose process is gone (same host, and that pid is
not running, or is running but started at another time, i.e. a reused pid) is taken over, with
a line in the run's log saying so. A lock held from another host cannot be checked from here;
it holds until its owner releases it or someone deletes it.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

SUFFIX = ".lock"
#: A lock file younger than this whose content cannot be read yet is being written: held.
WRITING_GRACE_S = 10.0
#: A takeover marker older than this was left by a process that died while taking over.
TAKEOVER_STALE_S = 30.0


def lock_path(run_path) -> Path:
    """Where the lock of the run whose file is ``run_path`` lives."""
    run_path = Path(run_path)
    return run_path.with_name(run_path.stem + SUFFIX)


def _process_start(pid: int) -> str | None:
    """The start time of process ``pid`` in clock ticks since boot (/proc), None where unknown."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = stat.rpartition(")")[2].split()
    return fields[19] if len(fields) > 19 else None


def _process_state(pid: int) -> str | None:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0]
    except (OSError, IndexError):
        return None


def pid_running(pid: int, started: str | None = None) -> bool:
    """Whether process ``pid`` runs on this host (and, if ``started`` is known, is the same
    process that started then, not a later one given the same pid). A zombie is not running."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # another user's process: it exists
    except OSError:
        return False
    if _process_state(pid) == "Z":
        return False
    if started is not None:
        now = _process_start(pid)
        if now is not None and now != started:
            return False
    return True


@dataclass(frozen=True)
class Holder:
    """Who holds a lock, as its file says."""

    host: str = "?"
    pid: int = -1
    started_utc: str = "?"
    process_start: str | None = None
    command: str = ""

    @classmethod
    def me(cls) -> "Holder":
        pid = os.getpid()
        return cls(socket.gethostname(), pid, time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
                   _process_start(pid), " ".join(sys.argv[:3]))

    def describe(self) -> str:
        if self.pid < 0:
            return "a process whose lock file is still being written"
        return f"process {self.pid} on host {self.host} since {self.started_utc}"

    def alive(self) -> bool | None:
        """True or False on this host; None for another host (cannot tell from here)."""
        if self.host != socket.gethostname():
            return None
        return pid_running(self.pid, self.process_start)


class RunLockHeld(RuntimeError):
    """The run is being computed by another process; ``holder`` says which."""

    def __init__(self, path: Path, holder: Holder | None, detail: str = ""):
        self.path, self.holder = path, holder
        who = holder.describe() if holder is not None else "a process whose lock file is still being written"
        text = f"it is being computed by {who} (lock file {path})"
        super().__init__(text + (f"; {detail}" if detail else ""))


def read_holder(path: Path) -> tuple[Holder | None, str]:
    """(holder, "") from a lock file; (None, why) when it cannot be read."""
    try:
        data = json.loads(path.read_text())
        return Holder(str(data["host"]), int(data["pid"]), str(data.get("started_utc", "?")),
                      data.get("process_start"), str(data.get("command", ""))), ""
    except FileNotFoundError:
        return None, "gone"
    except (OSError, ValueError, KeyError, TypeError) as err:
        return None, f"unreadable ({type(err).__name__})"


def held_by_other(run_path) -> Holder | None:
    """The live holder of the run's lock, if another process holds it (None: free, or stale)."""
    path = lock_path(run_path)
    if not path.exists():
        return None
    holder, why = read_holder(path)
    if holder is None:
        if why == "gone":
            return None
        try:
            fresh = time.time() - path.stat().st_mtime < WRITING_GRACE_S
        except OSError:
            return None
        return Holder(command="lock file being written") if fresh else None
    if holder.alive() is False:
        return None
    if holder.host == socket.gethostname() and holder.pid == os.getpid():
        return None  # this process (released on its way out)
    return holder


class RunLock:
    """The lock of one run; ``with RunLock(run_path, log_path):`` holds it for the block.

    :meth:`acquire` raises :class:`RunLockHeld` when another live process holds it. ``note``
    receives the takeover line (default: the run's log, and stderr).
    """

    def __init__(self, run_path, log_path=None, note=None):
        self.run_path = Path(run_path)
        self.path = lock_path(run_path)
        self.log_path = Path(log_path) if log_path is not None else None
        self.note = note
        self.held = False
        self._saved_sigterm = None

    # ------------------------------------------------------------------ taking it

    def acquire(self) -> "RunLock":
        self.path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(5):
            if self._create():
                self.held = True
                self._watch_sigterm()
                return self
            holder, why = read_holder(self.path)
            if holder is None:
                if why == "gone":
                    continue  # released meanwhile: try again
                try:
                    age = time.time() - self.path.stat().st_mtime
                except FileNotFoundError:
                    continue
                if age < WRITING_GRACE_S:
                    raise RunLockHeld(self.path, None)
                self._take_over(None, f"a lock file {why} and {age:.0f} s old")
                continue
            alive = holder.alive()
            if alive is False:
                self._take_over(holder, f"{holder.describe()}, which is no longer running")
                continue
            detail = "" if alive else ("held from another host, which cannot be checked from here; if that "
                                       f"process is gone, delete {self.path}")
            raise RunLockHeld(self.path, holder, detail)
        raise RunLockHeld(self.path, read_holder(self.path)[0], "the lock kept changing hands")

    def _create(self) -> bool:
        try:
            fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            return False
        me = Holder.me()
        with os.fdopen(fd, "w") as out:
            json.dump({"host": me.host, "pid": me.pid, "started_utc": me.started_utc,
                       "process_start": me.process_start, "command": me.command,
                       "run_file": self.run_path.name}, out)
            out.flush()
            os.fsync(out.fileno())
        return True

    def _take_over(self, holder: Holder | None, why: str) -> None:
        """Remove a stale lock, unless someone else is taking it over or took it meanwhile."""
        marker = self.path.with_name(self.path.name + ".takeover")
        try:
            fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                if time.time() - marker.stat().st_mtime > TAKEOVER_STALE_S:
                    marker.unlink(missing_ok=True)
            except OSError:
                pass
            time.sleep(0.05)
            return
        os.close(fd)
        try:
            now, _ = read_holder(self.path)
            if now == holder:  # still the stale one (not a fresh lock taken meanwhile)
                self.path.unlink(missing_ok=True)
                self._say(f"run {self.run_path.stem}: took over its lock {self.path}, left by {why}")
        finally:
            marker.unlink(missing_ok=True)

    def _say(self, line: str) -> None:
        if self.note is not None:
            self.note(line)
            return
        print(f"sphflow: {line}", file=sys.stderr)
        if self.log_path is not None:
            try:
                self.log_path.parent.mkdir(parents=True, exist_ok=True)
                with open(self.log_path, "a") as log:
                    log.write(f"{time.strftime('%Y-%m-%d %H:%M:%S')} {line}\n")
            except OSError:
                pass

    # ------------------------------------------------------------------ letting go

    def release(self) -> None:
        if not self.held:
            return
        self.held = False
        self._restore_sigterm()
        holder, _ = read_holder(self.path)
        if holder is not None and holder.pid == os.getpid() and holder.host == socket.gethostname():
            try:
                self.path.unlink()
            except FileNotFoundError:
                pass

    def _watch_sigterm(self) -> None:
        """SIGTERM while held: unwind (KeyboardInterrupt), so that the lock goes with the process."""
        if threading.current_thread() is not threading.main_thread():
            return
        if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
            self._saved_sigterm = signal.SIG_DFL
            signal.signal(signal.SIGTERM, _sigterm_to_interrupt)

    def _restore_sigterm(self) -> None:
        if self._saved_sigterm is not None and threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGTERM, self._saved_sigterm)
            self._saved_sigterm = None

    def __enter__(self) -> "RunLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def _sigterm_to_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt("SIGTERM")


__all__ = ["RunLock", "RunLockHeld", "Holder", "lock_path", "held_by_other", "read_holder", "pid_running"]
