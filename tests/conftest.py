"""Session-wide settings of the suite (issue 21, item 7: a suite that runs in minutes).

The suite runs in two pytest-xdist worker processes (``-n 2 --dist loadgroup`` in
pyproject.toml's addopts): most of its wall time is single-threaded Python (building reports,
writing netCDF files, starting dask clusters and CLI subprocesses, waiting on sleeps), which one
process leaves one of CI's two cores idle for.

Work units. ``loadgroup`` hands a worker one xdist group at a time; every test here is put in the
group of its file (what ``--dist loadfile`` did), so a module-scoped fixture (a shared small
physics run) is computed once, not once per worker, unless the test names a group of its own
(``@pytest.mark.xdist_group``): a long test that shares no module fixture, so that the two
workers can run a heavy file's tests side by side. The units are handed out in collection
order (``--no-loadscope-reorder``: pytest-xdist's default sorts them by their number of tests,
which started the one-test units, some of the longest, last), so the longest ones
(``LONGEST_FIRST``, measured) go first: started last, one of them would keep one worker busy
while the other had nothing left to do.

Two numba processes on two cores: numba's OpenMP threads spin-wait between parallel regions and
slow each other down many times over when two processes do so at once (README, docs/performance.md).
Passive waiting (``OMP_WAIT_POLICY=passive``, read by libgomp when numba first launches a
parallel kernel, so it must be set before any test runs one) makes a waiting thread sleep
instead. It changes no result: the thread count and the split of every loop over the threads are
the same, so the same floating-point operations run in the same order. Subprocesses started by
tests inherit it. ``setdefault``: a developer's own setting wins.

The kernels compile once per session: they are ``cache=True`` (numba's on-disk cache, in the
folder of this version of the source that importing sphflow picks, sphflow.kernel_cache), and as the session starts, the controller runs
tests/warm_numba_cache.py, which compiles every kernel signature the tests use (that script says
why two processes must not compile them at once). The workers and the CLI subprocesses the tests
start then load them. The warm-up is one process on one core (about 2 minutes on CI's two), so
the workers start beside it with the units that touch no kernel and start no process
(``BEFORE_THE_WARM_UP_ENDS``, measured); every other test waits for its end before it starts.
That list only orders the work: in a worker, until the warm-up has ended, a kernel's compile or
cache load, a cache write and a process start also wait for it, so a unit wrongly listed costs
time, never a cache written by two processes at once. With ``-n 0`` (``-p no:xdist`` alone
refuses addopts' ``-n 2``) there is one process, which compiles each kernel at its first call,
so nothing is warmed.
"""

from __future__ import annotations

import functools
import multiprocessing.process
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

os.environ.setdefault("OMP_WAIT_POLICY", "passive")

#: The longest work units (a file, or a group named by ``xdist_group``), longest first, from
#: ``pytest --durations=0`` on the 2-core VM (docs/performance.md, "the test suite"). The rest
#: follow in file order; a unit missing here only starts later.
LONGEST_FIRST = (
    "test_dam_break.py",
    "test_checkpoint.py",
    "test_run_lock.py",
    "test_straight_pipe.py",
    "test_installed_package.py",
    "test_inflow_study.py",
    "test_study_dask.py",
    "cuda_conduit",
    "dask_real_kill",
    "test_gpu_sweep.py",
    "test_cuda_backend.py",
    "test_inflow_2d.py",
    "test_hydrostatic.py",
    "gauge_cache_corrected",
    "test_slurm_example.py",
    "test_cli.py",
    "cuda_bench",
    "gauge_cache_matched",
    "dask_real_study",
)


#: The units (files) whose tests load or compile no numba kernel and start no process but the
#: harmless programs below, longest first (three of them were among the longest units): measured
#: by a -n 0 run in which those calls raised, 2026-12-17 (docs/performance.md). They go first,
#: beside the warm-up.
BEFORE_THE_WARM_UP_ENDS = (
    "test_report_at_a_glance.py",
    "test_pipeline.py",
    "test_report_build.py",
    "test_bad_inputs.py",
    "test_one_vocabulary.py",
    "test_study_sweep.py",
    "test_study_onset.py",
    "test_report_synthetic.py",
    "test_report_parts.py",
    "test_io_studyfile.py",
    "test_import_graph.py",
    "test_gauge_matching.py",
    "test_io_runfile.py",
    "test_compare_cases.py",
    "test_config.py",
    "test_limit_curves.py",
    "test_steady.py",
    "test_steady_replay.py",
    "test_hydraulics.py",
    "test_study_cost.py",
    "test_onset_map_achieved.py",
    "test_io_vtk.py",
    "test_classify.py",
    "test_scene_copies.py",
    "test_readme.py",
    "test_runlog.py",
)

#: The environment variable naming the file the controller creates when the warm-up has ended.
WARM_UP_ENDED = "SPHFLOW_TESTS_NUMBA_WARM_UP_ENDED"


def unit_of(item):
    mark = item.get_closest_marker("xdist_group")
    return mark.args[0] if mark.args else mark.kwargs["name"]


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    rank = {unit: k for k, unit in enumerate(BEFORE_THE_WARM_UP_ENDS + LONGEST_FIRST)}
    units = {}
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.path.name))
        units[item] = unit_of(item)
    # stable: a file's tests keep their order, and those in its own group stay together
    items.sort(key=lambda item: rank.get(units[item], len(rank)))


def pytest_sessionstart(session):
    config = session.config
    if hasattr(config, "workerinput") or not getattr(config.option, "numprocesses", None):
        return  # a worker, or no workers at all
    # before xdist's own pytest_sessionstart (trylast) starts the workers, which inherit it
    ended = Path(tempfile.mkdtemp(prefix="sphflow-numba-warm-up-")) / "ended"
    os.environ[WARM_UP_ENDED] = str(ended)
    start = time.monotonic()
    script = Path(__file__).with_name("warm_numba_cache.py")
    warm = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def wait():
        err = warm.communicate()[1]
        config._numba_warm = (time.monotonic() - start, warm.returncode, err)
        ended.touch()  # also when it failed: the tests that build a simulation will say what is wrong

    config._numba_warm_process = warm
    config._numba_warm_thread = threading.Thread(target=wait, daemon=True)
    config._numba_warm_thread.start()
    config._numba_waited = []


def pytest_sessionfinish(session, exitstatus):
    config = session.config
    if hasattr(config, "workerinput"):
        if _gate is not None:
            config.workeroutput["numba_warm_up_waited_s"] = _gate.waited_s
    elif hasattr(config, "_numba_warm_thread"):
        if exitstatus == pytest.ExitCode.INTERRUPTED:
            config._numba_warm_process.kill()  # numba writes each cache file whole (a rename)
        config._numba_warm_thread.join()  # a session of short tests ends after the cache is whole
        shutil.rmtree(Path(os.environ.pop(WARM_UP_ENDED)).parent, ignore_errors=True)


@pytest.hookimpl(optionalhook=True)  # xdist's hook: the controller, told a worker's figures
def pytest_testnodedown(node, error):
    waited = getattr(node, "workeroutput", {}).get("numba_warm_up_waited_s")
    if waited is not None:
        node.config._numba_waited.append(waited)


def pytest_terminal_summary(terminalreporter, config):
    if hasattr(config, "_numba_warm"):
        seconds, returncode, err = config._numba_warm
        if returncode != 0:
            terminalreporter.write_line(f"warming numba's cache failed:\n{err[-2000:]}")
        waited = ", ".join(f"{s:.1f} s" for s in config._numba_waited)
        terminalreporter.write_line(f"numba cache warmed in {seconds:.1f} s, beside the tests that need no kernel; "
                                    f"the workers waited for it {waited or '(not reported)'}")


class WarmUpGate:
    """In a worker: until the controller's warm-up has ended, make the calls that could compile a
    kernel, write numba's cache or start a process (which could) wait for that end."""

    def __init__(self, ended):
        self.ended = Path(ended)
        self.waited_s = 0.0
        self.lock = threading.RLock()
        self.originals = {}
        self.opened = False

    def install(self, targets, harmless=lambda *args, **kwargs: False):
        for cls, name in targets:
            original = cls.__dict__[name]
            self.originals[cls, name] = original
            setattr(cls, name, functools.wraps(original)(self.gated(original, harmless)))

    def gated(self, original, harmless):
        def call(*args, **kwargs):
            if not harmless(*args, **kwargs):
                self.wait()
            return original(*args, **kwargs)

        return call

    def wait(self):
        with self.lock:
            if self.opened:
                return
            start = time.monotonic()
            while not self.ended.exists():
                time.sleep(0.1)
            self.waited_s += time.monotonic() - start
            for (cls, name), original in self.originals.items():
                setattr(cls, name, original)
            self.originals.clear()
            self.opened = True


_gate = None


def pytest_configure(config):
    global _gate
    ended = os.environ.get(WARM_UP_ENDED)
    if hasattr(config, "workerinput") and ended and not Path(ended).exists():
        from numba.core import caching, dispatcher

        _gate = WarmUpGate(ended)
        # Dispatcher.compile loads from the cache or compiles; save_overload is every cache write
        _gate.install([(dispatcher.Dispatcher, "compile"), (caching.Cache, "save_overload")])


#: Programs a test may start before the warm-up ends: they run no Python, so no numba (the run
#: file's ``git rev-parse``, the report check's chromedriver and headless Chromium).
HARMLESS_PROGRAMS = {"git", "chromium", "chromedriver"}


def runs_a_harmless_program(popen, args, *rest, **kwargs):
    if kwargs.get("shell"):
        return False  # a command line may run anything after its first word
    program = args if isinstance(args, (str, bytes, os.PathLike)) else next(iter(args), "")
    program = kwargs.get("executable") or program
    return os.path.basename(os.fsdecode(program)) in HARMLESS_PROGRAMS


def pytest_collection_finish(session):
    if _gate is not None and not _gate.opened:
        # after collection, which starts processes of its own (importing numba_cuda does)
        _gate.install([(subprocess.Popen, "__init__")], harmless=runs_a_harmless_program)
        _gate.install([(multiprocessing.process.BaseProcess, "start")])


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_protocol(item, nextitem):
    if _gate is not None and unit_of(item) not in BEFORE_THE_WARM_UP_ENDS:
        _gate.wait()
