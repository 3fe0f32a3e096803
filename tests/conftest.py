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
order, so the longest ones (``LONGEST_FIRST``, measured) go first: started last, one of them
would keep one worker busy while the other had nothing left to do.

Two numba processes on two cores: numba's OpenMP threads spin-wait between parallel regions and
slow each other down many times over when two processes do so at once (README, docs/performance.md).
Passive waiting (``OMP_WAIT_POLICY=passive``, read by libgomp when numba first launches a
parallel kernel, so it must be set before any test runs one) makes a waiting thread sleep
instead. It changes no result: the thread count and the split of every loop over the threads are
the same, so the same floating-point operations run in the same order. Subprocesses started by
tests inherit it. ``setdefault``: a developer's own setting wins.

The kernels compile once per session: they are ``cache=True`` (numba's on-disk cache,
``sphflow/sph/__pycache__``), and before the workers start, the controller runs
tests/warm_numba_cache.py, which compiles every kernel signature the tests use (that script says
why two workers must not compile them at once). The workers and the CLI subprocesses the tests
start then load them. With ``-n 0`` (``-p no:xdist`` alone refuses addopts' ``-n 2``) there is
one process, which compiles each kernel at its first call, so nothing is warmed.
"""

from __future__ import annotations

import os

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
    "test_report_at_a_glance.py",
    "test_pipeline.py",
    "test_inflow_study.py",
    "test_study_dask.py",
    "cuda_conduit",
    "dask_real_kill",
    "test_report_build.py",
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


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    rank = {unit: k for k, unit in enumerate(LONGEST_FIRST)}
    units = {}
    for item in items:
        mark = item.get_closest_marker("xdist_group")
        if mark is None:
            unit = item.path.name
            item.add_marker(pytest.mark.xdist_group(unit))
        else:
            unit = mark.args[0] if mark.args else mark.kwargs["name"]
        units[item] = unit
    # stable: a file's tests keep their order, and those in its own group stay together
    items.sort(key=lambda item: rank.get(units[item], len(rank)))


def pytest_sessionstart(session):
    config = session.config
    if hasattr(config, "workerinput") or not getattr(config.option, "numprocesses", None):
        return  # a worker, or no workers at all
    import subprocess
    import sys
    import time
    from pathlib import Path

    start = time.monotonic()
    script = Path(__file__).with_name("warm_numba_cache.py")
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True)
    if done.returncode != 0:  # the tests that build a simulation will say what is wrong
        print(f"warming numba's cache failed:\n{done.stderr[-2000:]}", file=sys.stderr)
    config._numba_warm_s = time.monotonic() - start


def pytest_terminal_summary(terminalreporter, config):
    if hasattr(config, "_numba_warm_s"):
        terminalreporter.write_line(f"numba cache warmed before the workers started: {config._numba_warm_s:.1f} s")
