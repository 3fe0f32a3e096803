"""Cheap stand-ins for sphflow.run.run_one, importable by dask workers (no tests here).

Each writes a valid run file with sphflow.io after a short sleep, and records its call in a
ledger file so that tests can tell which runs were computed by which sweep. Behaviour is set
through environment variables because dask workers and CLI subprocesses inherit them:

* ``SPHFLOW_FAKE_SLEEP``  seconds to sleep before writing (default 0.2);
* ``SPHFLOW_FAKE_LEDGER`` file that gets one line "run_id pid" per call (unset: no ledger);
* ``SPHFLOW_FAKE_JUNK``   "1": first put junk bytes at the final path, as a non-atomic writer
  interrupted halfway would leave, so that a killed sweep leaves half-written files behind.

The flow class is synthetic (:func:`synthetic_class`): helical iff Fr0 > :func:`onset_froude`
(h0/D), so the onset search has a known answer; scenes without those fields are no_turning.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

import numpy as np

from sphflow.config import run_id, to_dict
from sphflow.io.runfile import build_run_dataset, write_run_file


def onset_froude(h0_over_D: float) -> float:
    """The synthetic onset curve: Fr0 = 3.6 - 3 h0/D (2.4 at h0/D = 0.4, 1.8 at 0.6)."""
    return 3.6 - 3.0 * h0_over_D


def synthetic_class(config) -> int:
    """helical iff Fr0 > onset_froude(h0/D); Courant > 0.85 is "unstable", delta_z = 5 dp "choking"."""
    if config.numerics.courant > 0.85:
        return 3
    scene = config.scene
    if hasattr(scene, "froude") and hasattr(scene, "h0_over_D"):
        if getattr(scene, "buffer_offset_dp", 1.0) == 5.0:
            return 2
        return 1 if scene.froude > onset_froude(scene.h0_over_D) else 0
    return 0


def write_valid_run_file(config, run_path, flow_class: int, wall: float = 0.0) -> Path:
    t = np.array([0.0, 0.1])
    sections = 3
    ds = build_run_dataset(
        time=t, s=np.array([-0.3, 0.0, 0.1]), theta_deg=np.array([math.nan, 0.0, 12.7]),
        section_kind=np.array(["gauge", "bend", "bend"]),
        series={"surface_elevation": np.full((t.size, sections, 2), 0.05)},
        means={},
        results={"flow_class": flow_class, "beta": 22.5 if flow_class == 1 else math.nan, "xi": 0.1,
                 "gauge_met": 1.0},  # a synthetic run is at the inflow it was asked for
        attrs={"run_id": run_id(config), "parameters": to_dict(config), "status": "complete",
               "wall_time_s": float(wall), "steps": 10, "particles": 100, "particle_steps": 1000,
               "simulated_time_s": 0.1},
    )
    return write_run_file(ds, run_path)


def fake_run(config, run_path, log_path, **kwargs) -> str:
    """Sleep, then write a complete run file with the synthetic class (the run_one contract)."""
    run_path, log_path = Path(run_path), Path(log_path)
    sleep = float(os.environ.get("SPHFLOW_FAKE_SLEEP", "0.2"))
    ledger = os.environ.get("SPHFLOW_FAKE_LEDGER")
    if ledger:
        with open(ledger, "a") as f:
            f.write(f"{run_path.stem} {os.getpid()}\n")
    if os.environ.get("SPHFLOW_FAKE_JUNK") == "1":
        run_path.write_bytes(b"CDF\x01 half-written")
    with open(log_path, "a") as log:  # append, as run_one should: a retry keeps the failure before it
        log.write(f"fake run {run_path.stem} allow_unsafe={kwargs.get('allow_unsafe', ())} "
                  f"checkpoint_every={kwargs.get('checkpoint_every')}\n")
    time.sleep(sleep)
    write_valid_run_file(config, run_path, synthetic_class(config), sleep)
    return "complete"


def fake_run_no_unsafe(config, run_path, log_path) -> str:
    """Like fake_run but without the allow_unsafe keyword (the current run_one signature)."""
    return fake_run(config, run_path, log_path)


def flaky_run(config, run_path, log_path) -> str:
    """Fails (an infrastructure error) on the first call for each run, then works."""
    marker = Path(run_path).with_suffix(".tried")
    if not marker.exists():
        marker.write_text("1")
        raise OSError("simulated lost mount")
    return fake_run(config, run_path, log_path)


def broken_run(config, run_path, log_path) -> str:
    """Always fails for infrastructure reasons."""
    raise RuntimeError("simulated broken node")
