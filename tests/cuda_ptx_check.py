"""Compile every kernel of the CUDA backend to PTX for a real device, without a GPU (run by hand).

The simulator tests (tests/test_cuda_backend.py) run the kernels as Python, which never types or
lowers them for a device. This script does: it runs those tests under the simulator once,
recording each kernel launch's argument types, then compiles every kernel at every recorded
signature with numba-cuda's real target to PTX (default sm_90), with libNVVM and NVRTC only.

    pip install --target /tmp/nvvm 'nvidia-cuda-nvcc==13.*'            # libNVVM (about 320 MB)
    pip install --target /tmp/nvrtc --no-deps 'nvidia-cuda-nvrtc==13.*'
    cp /tmp/nvrtc/nvidia/cu13/lib/* /tmp/nvvm/nvidia/cu13/lib/         # NVRTC beside libNVVM
    PYTHONPATH=/tmp/nvvm CUDA_HOME=/tmp/nvvm/nvidia/cu13 python tests/cuda_ptx_check.py [--cc 9.0]

Exit status 0 when every signature compiles. It does not show that the PTX runs correctly, nor how fast.
Not collected by pytest (the name does not start with test_): CI has no libNVVM.
"""

from __future__ import annotations

import argparse
import os
import pickle
import subprocess
import sys
import tempfile
import traceback
from pathlib import Path

TESTS = Path(__file__).resolve().parent
SIMULATOR_TESTS = ("test_device_sort_pieces_scan_and_stabilise", "test_dam_break_2d_rates_and_steps_match_the_cpu_backend",
                   "test_tank_3d_with_options_matches_the_cpu_backend_through_samples_and_a_checkpoint",
                   "test_conduit_copies_the_state_to_the_host_only_when_a_reader_is_due")


def record(out: str) -> None:
    """Under the simulator: run the tests, pickle {kernel name: [argument types]} to ``out``."""
    import numba
    from numba.cuda.simulator import kernel as simulated

    signatures: dict = {}
    launch = simulated.FakeCUDAKernel.__call__

    def typeof(a):
        if hasattr(a, "_ary"):  # a simulated device array
            return numba.typeof(a._ary)
        if a is None:
            return numba.types.none
        if isinstance(a, tuple):
            items = [typeof(x) for x in a]
            return numba.types.UniTuple(items[0], len(items)) if len(set(items)) == 1 else numba.types.Tuple(items)
        return numba.typeof(a)

    def recording(self, *args):
        if not self._device:  # kernels only: their device functions are compiled with them
            signatures.setdefault(self.fn.__name__, set()).add(tuple(typeof(a) for a in args))
        return launch(self, *args)

    simulated.FakeCUDAKernel.__call__ = recording
    sys.path.insert(0, str(TESTS))
    import test_cuda_backend

    for name in SIMULATOR_TESTS:
        getattr(test_cuda_backend, name)()
    with open(out, "wb") as f:
        pickle.dump({k: sorted(v, key=str) for k, v in signatures.items()}, f)


def compile_all(signatures_file: str, cc: tuple[int, int]) -> int:
    """With numba-cuda's real target and no GPU: compile each recorded signature to PTX."""
    from numba import cuda

    class NoDevice:  # what the backend and numba-cuda ask of the current device
        name = b"none (PTX check)"
        compute_capability = cc

    cuda.get_current_device = NoDevice
    import numba.cuda.dispatcher as dispatcher

    dispatcher.get_current_device = NoDevice
    from sphflow.sph import cuda_backend

    assert not cuda_backend.SIMULATOR
    with open(signatures_file, "rb") as f:
        signatures = pickle.load(f)
    compiled, failed = 0, 0
    for name, variants in sorted(signatures.items()):
        for signature in variants:
            try:
                cuda.compile_ptx(getattr(cuda_backend, name).py_func, signature, cc=cc)
                compiled += 1
            except Exception as err:
                failed += 1
                print(f"FAILED {name}{signature}:\n{''.join(traceback.format_exception_only(err))}")
    print(f"{len(signatures)} kernels, {compiled} signatures compiled to PTX for sm_{cc[0]}{cc[1]}, {failed} failed")
    return 1 if failed or not compiled else 0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cc", default="9.0", help="compute capability to compile for (default 9.0, H100/H200)")
    p.add_argument("--record", metavar="FILE", help=argparse.SUPPRESS)  # the simulator half, in its own process
    args = p.parse_args()
    if args.record:
        record(args.record)
        return 0
    try:
        cc = tuple(int(v) for v in args.cc.split("."))
        assert len(cc) == 2
    except (ValueError, AssertionError):
        p.error(f"--cc = {args.cc!r} is out of range: allowed MAJOR.MINOR, e.g. 9.0")
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "signatures.pkl")
        env = dict(os.environ, NUMBA_ENABLE_CUDASIM="1")
        subprocess.run([sys.executable, __file__, "--record", out], env=env, check=True)
        os.environ.pop("NUMBA_ENABLE_CUDASIM", None)
        return compile_all(out, cc)


if __name__ == "__main__":
    sys.exit(main())
