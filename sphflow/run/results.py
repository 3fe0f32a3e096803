"""A finished conduit run's results and its run file's dataset, from its probe record.

The results over the steady window are sphflow.diagnostics.summary.window_results (the same
function the steady-window replay calls); here they are put together with what the run and
its scene add: the reference profile's CV(RMSE), the achieved inflow, the gauge match's record,
the provenance attributes and the end-of-run section pictures.
"""

from __future__ import annotations

import json
import math

import numba
import numpy as np

from ..config import RunConfig, run_id, to_dict
from ..diagnostics.classify import UNSTABLE
from ..diagnostics.loss import profile_cv_rmse
from ..diagnostics.summary import window_results
from ..hydraulics import measured_froude_number
from ..io.runfile import build_run_dataset
from ..scenes.base import SceneSetup
from ..scenes.conduit_facts import ConduitFacts
from ..sph.state import FLUID
from .recorder import Recorder


def results_dataset(config: RunConfig, setup: SceneSetup[ConduitFacts], sim, recorder: Recorder, failure: str,
                    reference, reference_path, wall: float):
    """(the run file's dataset, the summary for the log) of a finished conduit run."""
    facts = setup.facts
    arrays = recorder.arrays()
    n_samples = len(arrays["time"])
    steady = recorder.detector.steady_slice()
    dp, D = config.numerics.dp, facts.diameter
    entered = facts.inflow.entered + recorder.initial_fluid
    leaked = int(arrays["leaked_particles"][-1]) if n_samples else 0
    found = window_results(
        arrays=arrays, gauge_discharge=np.asarray(recorder.gauge_discharge, dtype=np.float64), steady=steady,
        window=recorder.window, theta_deg=recorder.theta, section_kind=recorder.kinds, s=recorder.s,
        gauge=recorder.gauge, h0=facts.h0, diameter=D, dp=dp, t_end=config.time.t_end,
        invert_z=facts.centreline.invert_z, mean_velocity=facts.mean_velocity, gravity=config.fluid.gravity,
        failure=failure, leaked=leaked, entered=entered)
    flow_class, angles, evidence = found.flow_class, found.angles, found.evidence
    mean_surface, mean_energy, xi = found.mean_surface, found.mean_energy, found.xi
    gauge_mean, discharge_mean = found.gauge_mean, found.discharge_mean
    cv = math.nan
    if reference is not None and flow_class != UNSTABLE:
        axis, positions, z_ref = reference
        cv, why = profile_cv_rmse(axis, positions, z_ref, recorder.theta, recorder.s, mean_surface[:, 0])
        if why:
            evidence["cv_rmse"] = why
    results = {"flow_class": int(flow_class), "beta": angles["beta_invert"], **angles, "xi": xi,
               "xi_std_error": found.xi_std_error, "cv_rmse": cv,
               "steady_from": float(arrays["time"][steady.start]) if steady is not None else math.nan,
               "gauge_depth_mean": gauge_mean, "discharge_mean": discharge_mean,
               **achieved_inflow(gauge_mean, discharge_mean, facts.h0, D, config.fluid.gravity,
                                 config.scene.gauge_tolerance)}
    particles = int(np.max(arrays["active_particles"])) if n_samples else sim.state.count(FLUID)
    attrs = {
        "run_id": run_id(config), "parameters": to_dict(config), "status": "complete",
        "failure_reason": failure or evidence.get("reason", "") if flow_class == UNSTABLE else "",
        "classification_evidence": evidence, "wall_time_s": wall, "steps": sim.steps,
        "particles": sim.state.n_active, "particle_steps": sim.particle_steps,
        "simulated_time_s": sim.time,
        "title": f"sphflow run {run_id(config)}: {config.scene.name}",
        "prescribed_discharge": facts.discharge, "h0": facts.h0, "buffer_rows": facts.buffer_rows,
        "buffer_velocity": facts.inflow.velocity, "fluid_particles_max": particles,
        "pair_interactions": sim.pair_interactions,
        "gauge_matching": gauge_matching_record(config, facts),
        "numba_threads": numba.get_num_threads(),
        # like the thread count, the neighbour grid changes a run's sums at round-off level only
        # (sphflow.sph.neighbours.CELLS_PER_SUPPORT); kept so that runs of each grid can be told apart
        "cell_side_over_h": sim.grid.cell_size / sim.h,
    }
    if reference_path:
        attrs["reference_profile"] = str(reference_path)
    ds = build_run_dataset(
        time=arrays["time"], s=recorder.s, theta_deg=recorder.theta, section_kind=recorder.kinds,
        series={k: v for k, v in arrays.items() if k != "time"},
        means={"mean_surface_elevation": mean_surface, "mean_specific_energy": mean_energy},
        results=results, attrs=attrs, snapshot=section_snapshot(facts.probe, sim.state, recorder.kinds))
    summary = {**results, "run_id": attrs["run_id"], "wall_time_s": wall, "steps": sim.steps,
               "particle_steps": sim.particle_steps, "simulated_time_s": sim.time,
               "failure_reason": attrs["failure_reason"], "evidence": evidence,
               "particle_steps_per_second": sim.particle_steps / wall if wall > 0 else math.nan}
    return ds, summary


def achieved_inflow(gauge_mean: float, discharge_mean: float, h0: float, diameter: float, gravity: float,
                    tolerance: float) -> dict:
    """The inflow the run achieved at its gauge (steady-window means), against the nominal one:
    h0/D and Fr0 = Q / sqrt(g D h^4) from the measured depth and discharge, and whether the
    depth is within the gauge tolerance of h0 (1/0; NaN when the run has no steady mean)."""
    if not (math.isfinite(gauge_mean) and gauge_mean > 0.0):
        return {"h0_over_D_achieved": math.nan, "froude_achieved": math.nan, "gauge_met": math.nan}
    return {"h0_over_D_achieved": gauge_mean / diameter,
            "froude_achieved": measured_froude_number(discharge_mean, gauge_mean, diameter, gravity),
            "gauge_met": float(abs(gauge_mean / h0 - 1.0) <= tolerance)}


def section_snapshot(probe, state, kinds: np.ndarray) -> dict:
    """The particles of the gauge and bend sections at the end of the run (cross-section pictures:
    the approach flow at the gauge, and the wave at beta)."""
    parts = {name: [] for name in ("snapshot_section", "snapshot_eta", "snapshot_zeta", "snapshot_u")}
    for k in np.flatnonzero(np.isin(kinds, ("gauge", "bend"))):
        p = probe.section_particles(state, int(k))
        parts["snapshot_section"].append(np.full(p["eta"].size, int(k)))
        parts["snapshot_eta"].append(p["eta"])
        parts["snapshot_zeta"].append(p["zeta"])
        parts["snapshot_u"].append(p["u"])
    return {name: np.concatenate(v) if v else np.zeros(0) for name, v in parts.items()}


def gauge_matching_record(config: RunConfig, facts: ConduitFacts) -> str:
    """JSON of how the buffer column was chosen (the controller's record, or why there was none)."""
    controller = facts.gauge_controller
    if controller is not None:
        return json.dumps(controller.record(), default=float)
    scene = config.scene
    if getattr(scene, "buffer_rows", 0):
        why = "off: buffer_rows set by hand"
    elif getattr(scene, "inflow_mode", "") == "preload":
        why = "off: a preloaded column cannot change; the column moves at the uniform-flow velocity V0"
    else:
        why = "off: scene.match_gauge = false; the column moves at the uniform-flow velocity V0"
    return json.dumps({"outcome": why, "matched": False, "particles_per_slice": facts.particles_per_buffer_slice})
