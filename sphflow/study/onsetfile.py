"""The onset-search result file, ``results/<study>/onset.nc``: one row per h0/D, one per probe.

Reports draw the onset curve from files alone, so the search writes what it found next to
the study file: the final bracket and its middle for every h0/D, why each search ended, the
screening estimate it started from (labelled as the approximation it is), and every probe
with its Fr0, flow class and run_id (the run files hold the rest).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from ..io.runfile import CONVENTIONS, atomic_write, flow_class_attrs
from .onset import OnsetResult
from .onset import OnsetSettings


def onset_dataset(results: list[OnsetResult], settings: OnsetSettings, study_name: str,
                  probe_ids: dict[tuple[float, float], str]) -> xr.Dataset:
    """Per-h0/D results along ``h0_over_D`` and the probes along ``probe``."""
    eta = np.array([r.h0_over_D for r in results], dtype=float)
    probes = [(r.h0_over_D, f, c) for r in results for f, c in r.probes]
    ds = xr.Dataset(
        {
            "froude_onset": ("h0_over_D", [r.froude_onset for r in results],
                             {"units": "1", "long_name": "onset Fr0 of helical flow: middle of the final bracket "
                                                         "(NaN unless a no_turning/helical bracket was found)"}),
            "froude_lo": ("h0_over_D", [r.froude_lo for r in results],
                          {"units": "1", "long_name": "highest Fr0 probed with no_turning flow below the onset"}),
            "froude_hi": ("h0_over_D", [r.froude_hi for r in results],
                          {"units": "1", "long_name": "lowest Fr0 probed with helical flow"}),
            "screening_froude": ("h0_over_D", [r.screening_froude for r in results],
                                 {"units": "1", "long_name": "APPROXIMATE screening estimate of the onset Fr0 "
                                  "(Knapp-Ippen, sphflow.hydraulics.screening_onset_froude), used only to place "
                                  "the first bracket"}),
            "probes": ("h0_over_D", np.array([len(r.probes) for r in results], dtype=np.int32),
                       {"units": "1", "long_name": "number of runs the search made"}),
            "search_status": ("h0_over_D", np.array([r.status for r in results], dtype=str),
                              {"long_name": "converged, stopped or running (not finished in this sweep)"}),
            "search_reason": ("h0_over_D", np.array([r.reason for r in results], dtype=str),
                              {"long_name": "why the search ended"}),
            "first_bracket": ("h0_over_D", np.array([r.first_guess_note for r in results], dtype=str),
                              {"long_name": "where the first bracket came from"}),
            "probe_h0_over_D": ("probe", np.array([p[0] for p in probes], dtype=float), {"units": "1"}),
            "probe_froude": ("probe", np.array([p[1] for p in probes], dtype=float), {"units": "1"}),
            "probe_flow_class": ("probe", np.array([p[2] for p in probes], dtype=np.int8), flow_class_attrs()),
            "probe_run_id": ("probe", np.array([probe_ids.get((p[0], p[1]), "") for p in probes], dtype=str),
                             {"long_name": "run_id of the probe's run file in runs/"}),
        },
        coords={"h0_over_D": ("h0_over_D", eta, {"units": "1", "long_name": "relative inflow depth h0/D"})},
        attrs={
            "Conventions": CONVENTIONS,
            "title": f"sphflow study {study_name}: onset of helical flow",
            "study": study_name,
            "tolerance": settings.tolerance,
            "max_runs": settings.max_runs,
            "bracket_half_width": settings.bracket_half_width,
            "widen_factor": settings.widen_factor,
            "froude_min": settings.froude_min,
            "froude_max": settings.froude_max,
        },
    )
    return ds


def write_onset_file(ds: xr.Dataset, path: Path) -> Path:
    return atomic_write(path, lambda tmp: ds.to_netcdf(tmp, engine="netcdf4", format="NETCDF4"))


__all__ = ["onset_dataset", "write_onset_file"]
