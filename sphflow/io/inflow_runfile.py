"""Run files of the reference paper's 2D inflow test (``run_kind = "inflow_2d"``, the paper's section 1, Fig. 5).

A channel_2d run is no conduit run: it has no sections, no flow class and no beta. What it
measured (sphflow.run.inflow_2d) goes into its own layout, beside the conduit schema
in docs/run_file_schema.md, with the same global attributes, atomic write and completeness
rule (sphflow.io.runfile.REQUIRED_BY_KIND):

- ``time`` (s) with the series ``bouncing`` (fluid particles moving up faster than a share of
  the inflow velocity), ``depth`` (time, probe; m) and ``min_gap_dp`` (smallest distance from
  fluid to the first wall layer, in dp);
- ``probe_x`` (probe; m): where the depth is measured;
- the particles when the front is half-way down the channel and at the end (coordinate
  ``snapshot_time``, s), ``snapshot_x``, ``snapshot_z`` (m) and ``snapshot_kind`` (0 fluid,
  1 wall, 2 buffer, 3 gone) along (``snapshot``, ``particle``), for the two rows of the
  Fig. 5 picture; a snapshot with fewer particles is padded with NaN positions and kind 3;
- scalars, over the samples after ``settle_time_s`` (the front has left the channel):
  ``mean_bouncing``, ``smallest_gap_dp``, ``depth_mid`` (mean depth at mid-channel) and
  ``numerically_failed`` (1 when the run stopped on a numerical failure, with the reason in
  ``failure_reason``; its other results are then NaN).
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np
import xarray as xr

from .runfile import INFLOW_2D, _global_attrs

GONE_KIND = 3  # sphflow.sph.state.GONE: padding of a snapshot with fewer particles

#: Scalar results of an inflow run (name -> (units, long_name)); the study file gathers them.
INFLOW_RESULTS: dict[str, tuple[str, str]] = {
    "mean_bouncing": ("1", "mean number of fluid particles moving upward faster than the bounce speed, "
                           "once settled"),
    "smallest_gap_dp": ("1", "smallest distance from fluid to the first wall layer once settled, in dp"),
    "depth_mid": ("m", "mean flow depth at mid-channel once settled (colour function)"),
    "numerically_failed": ("1", "1 when the run stopped on a numerical failure (see failure_reason), else 0"),
}


def build_inflow_dataset(result, attrs: Mapping[str, Any], failure: str = "") -> xr.Dataset:
    """The run dataset of one inflow test (an :class:`sphflow.run.inflow_2d.InflowResult`).

    ``attrs`` are the global attributes of sphflow.io.runfile (run_id, parameters, status,
    costs); ``run_kind``, the bounce rule and the settle time are added here.
    """
    settled = result.settled() if len(result.times) else np.zeros(0, dtype=bool)
    have = bool(settled.any()) and not failure
    depths = np.asarray(result.depths, dtype=np.float64).reshape(len(result.times), len(result.probe_x))
    with np.errstate(invalid="ignore"):
        mean_depth = np.nanmean(depths[settled], axis=0) if have else np.full(len(result.probe_x), math.nan)
    mid = int(np.argmin(np.abs(result.probe_x - 0.5 * (result.probe_x.min() + result.probe_x.max())))) \
        if len(result.probe_x) else 0
    scalars = {
        "mean_bouncing": result.mean_bouncing if have else math.nan,
        "smallest_gap_dp": result.smallest_gap_dp if have else math.nan,
        "depth_mid": float(mean_depth[mid]) if len(mean_depth) else math.nan,
    }
    snaps = [snap for snap in (result.early_snapshot, result.snapshot) if snap]
    width = max((len(snap["x"]) for snap in snaps), default=0)
    positions = {axis: np.full((len(snaps), width), math.nan) for axis in ("x", "z")}
    kinds = np.full((len(snaps), width), GONE_KIND, dtype=np.int8)
    for k, snap in enumerate(snaps):
        count = len(snap["x"])
        positions["x"][k, :count], positions["z"][k, :count] = snap["x"], snap["z"]
        kinds[k, :count] = snap["kind"]
    data_vars = {
        "bouncing": ("time", np.asarray(result.bouncing, dtype=np.float64),
                     {"units": "1", "long_name": "fluid particles moving upward faster than the bounce speed"}),
        "depth": (("time", "probe"), depths, {"units": "m", "long_name": "flow depth at the probe (colour function)"}),
        "min_gap_dp": ("time", np.asarray(result.min_gap_dp, dtype=np.float64),
                       {"units": "1", "long_name": "smallest distance from fluid to the first wall layer, in dp"}),
        "mean_depth": ("probe", mean_depth, {"units": "m", "long_name": "mean flow depth at the probe once settled"}),
        "snapshot_x": (("snapshot", "particle"), positions["x"],
                       {"units": "m", "long_name": "particle x at the snapshot time (along the flow)"}),
        "snapshot_z": (("snapshot", "particle"), positions["z"],
                       {"units": "m", "long_name": "particle z at the snapshot time (up)"}),
        "snapshot_kind": (("snapshot", "particle"), kinds,
                          {"units": "1", "long_name": "particle kind", "flag_values": np.arange(4, dtype=np.int8),
                           "flag_meanings": "fluid wall buffer gone"}),
    }
    for name, value in scalars.items():
        units, long_name = INFLOW_RESULTS[name]
        data_vars[name] = ((), float(value), {"units": units, "long_name": long_name})
    data_vars["numerically_failed"] = ((), np.int8(1 if failure else 0),
                                       {"units": "1", "long_name": INFLOW_RESULTS["numerically_failed"][1]})
    coords = {
        "time": ("time", np.asarray(result.times, dtype=np.float64),
                 {"units": "s", "long_name": "simulated time of the sample"}),
        "probe_x": ("probe", np.asarray(result.probe_x, dtype=np.float64),
                    {"units": "m", "long_name": "x of the depth probe (inflow section at x = 0)"}),
        "snapshot_time": ("snapshot", np.array([float(snap["time"]) for snap in snaps]),
                          {"units": "s", "long_name": "simulated time of the particle snapshot"}),
    }
    extra = {"run_kind": INFLOW_2D, "delta_z_over_dp": float(result.offset_dp),
             "settle_time_s": float(result.settle_time), "failure_reason": failure}
    return xr.Dataset(data_vars, coords=coords, attrs=_global_attrs({**attrs, **extra}))


def snapshots_of(ds: xr.Dataset) -> list[dict]:
    """The particle snapshots of an inflow run file, earliest first, as sphflow.report.inflow
    draws them (the padding dropped)."""
    out = []
    for k in range(ds.sizes.get("snapshot", 0)):
        x = ds["snapshot_x"].values[k]
        real = np.isfinite(x)
        out.append({"x": x[real], "z": ds["snapshot_z"].values[k][real], "kind": ds["snapshot_kind"].values[k][real],
                    "delta_z_over_dp": float(ds.attrs["delta_z_over_dp"]),
                    "time": float(ds["snapshot_time"].values[k])})
    return out


__all__ = ["INFLOW_RESULTS", "build_inflow_dataset", "snapshots_of"]
