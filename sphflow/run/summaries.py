"""What ``sphflow run`` says about a finished run, read back from its run file, per run kind.

Each kind's summary lines go to stdout, its warnings to stderr (sphflow.cli prints them). A
warning marks an answer that the run could not establish or that belongs to another inflow
than the one asked for.
"""

from __future__ import annotations

import json
import math

import xarray as xr

from ..config import RunConfig


def _number(value: float, unit: str = "") -> str:
    return "-" if value != value else f"{value:.4g}{unit}"


def conduit_summary_lines(ds: xr.Dataset, flow_class: str) -> list[str]:
    """The class, wave angles, xi, CV(RMSE), steady start, achieved inflow, gauge match and costs."""
    evidence = json.loads(ds.attrs.get("classification_evidence", "{}"))
    lines = [f"class            {flow_class}"]
    if ds.attrs.get("failure_reason"):
        lines.append(f"reason           {ds.attrs['failure_reason']}")
    elif flow_class == "inconclusive":
        lines.append(f"reason           {evidence.get('reason', '')}")
    lines.append(f"beta (invert)    {_number(float(ds['beta_invert']), ' deg')}  the paper's beta: the wave that "
                 f"crossed the crown reaches the invert")
    lines.append(f"beta (crown)     {_number(float(ds['beta_crown']), ' deg')}  the outer-wall wave reaches the crown")
    xi_line = f"xi               {_number(float(ds['xi']))}"
    if "xi_std_error" in ds and math.isfinite(float(ds["xi_std_error"])):
        xi_line += f" (standard error {float(ds['xi_std_error']):.2g})"
    lines.append(xi_line)
    xi_warning = evidence.get("xi_warning")
    if xi_warning:
        lines.append(f"                 warning: {xi_warning}")
    lines.append(f"cv_rmse          {_number(float(ds['cv_rmse']))}")
    lines.append(f"steady from      {_number(float(ds['steady_from']), ' s')} (simulated "
                 f"{ds.attrs['simulated_time_s']:.3g} s)")
    lines.append(f"gauge depth      {_number(float(ds['gauge_depth_mean']), ' m')} (h0 = {ds.attrs['h0']:.4g} m; "
                 f"achieved h0/D = {_number(float(ds['h0_over_D_achieved']))}, Fr0 = "
                 f"{_number(float(ds['froude_achieved']))})")
    lines.append(f"discharge        {_number(float(ds['discharge_mean']), ' m3/s')} (Q = "
                 f"{ds.attrs['prescribed_discharge']:.4g} m3/s)")
    match = json.loads(ds.attrs.get("gauge_matching", "{}"))
    if match:
        detail = f", {match['corrections']} correction(s), from {match['started_from']}" if "corrections" in match else ""
        lines.append(f"gauge match      {match['outcome']}: {match['particles_per_slice']} particles per buffer "
                     f"slice{detail}")
    lines.append(_cost_line(ds))
    resumed = json.loads(ds.attrs.get("resumed_at_s", "[]"))
    if resumed:
        lines.append(f"resumed          from checkpoints at t = {', '.join(f'{t:.4g}' for t in resumed)} s")
    return lines


def conduit_warnings(ds: xr.Dataset, flow_class: str, config: RunConfig) -> list[str]:
    """A gauge depth that missed h0 beyond the tolerance; a class the run could not establish."""
    found = []
    if float(ds["gauge_met"]) == 0.0:
        found.append(f"the achieved gauge depth misses h0 by more than scene.gauge_tolerance = "
                     f"{config.scene.gauge_tolerance:g}: the class belongs to the achieved h0/D and Fr0 above, not "
                     f"to the nominal ones")
    if flow_class == "inconclusive":
        found.append("the run could not establish its flow class (see reason); run it longer "
                     "(--set time.t_end=...) or finer")
    return found


def inflow_summary_lines(ds: xr.Dataset, outcome: str) -> list[str]:
    """The outcome, bouncing, the smallest fluid-to-wall gap, the mid-channel depth and costs."""
    lines = [f"outcome          {outcome}"]
    if ds.attrs.get("failure_reason"):
        lines.append(f"reason           {ds.attrs['failure_reason']}")
    lines.append(f"bouncing         {_number(float(ds['mean_bouncing']))} fluid particles moving up faster than "
                 f"{ds.attrs['bounce_speed_m_s']:.3g} m/s (mean from t = {ds.attrs['settle_time_s']:.3g} s)")
    lines.append(f"smallest gap     {_number(float(ds['smallest_gap_dp']), ' dp')} from fluid to the first wall layer")
    lines.append(f"depth            {_number(float(ds['depth_mid']), ' m')} at mid-channel")
    lines.append(_cost_line(ds))
    return lines


def inflow_warnings(ds: xr.Dataset, outcome: str, config: RunConfig) -> list[str]:
    """None: an inflow test's outcome (stable or unstable) is always established."""
    return []


def _cost_line(ds: xr.Dataset) -> str:
    return (f"wall time        {ds.attrs['wall_time_s']:.1f} s, {ds.attrs['steps']} steps, "
            f"{ds.attrs['particles']} particles, {ds.attrs['particle_steps_per_second']:.3g} particle-steps/s")
