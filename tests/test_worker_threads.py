"""A dask worker that imported numba before its nanny set NUMBA_NUM_THREADS can still compile.

``sphflow pipeline quick`` (the README's main job) failed both runs on a machine with a cold
numba cache: the local cluster's worker processes, spawned from the ``sphflow`` console script,
import it again as their main module and with it numba, before the nanny sets the worker's
NUMBA_NUM_THREADS; numba's configuration then held the machine default, the run launched the
thread pool, and the first compile re-read the environment and raised "Cannot set
NUMBA_NUM_THREADS to a different value once the threads have been launched". Here that order is
replayed in a fresh process (numba imported with 2 threads configured, the environment then set
to 1), so the test does not depend on the machine's core count or on the cache.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

SCRIPT = textwrap.dedent("""
    import os
    import numba                      # configured from NUMBA_NUM_THREADS=2, as imported by the main module
    os.environ["NUMBA_NUM_THREADS"] = "1"   # what the nanny sets afterwards
    from sphflow.study.executors import _limit_threads
    _limit_threads(1)

    @numba.njit(parallel=True)
    def total(a):
        s = 0.0
        for i in numba.prange(a.shape[0]):
            s += a[i]
        return s

    import numpy as np
    print(total(np.ones(100)), numba.get_num_threads())
""")


def test_a_worker_that_imported_numba_early_compiles_its_first_kernel():
    env = {**os.environ, "NUMBA_NUM_THREADS": "2", "PYTHONPATH": str(REPO)}
    done = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == ["100.0", "1"]
