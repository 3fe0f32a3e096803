"""One netCDF4 file per run: what the run measured, what it concluded, and how it was made.

The layout is the contract in docs/run_file_schema.md. Everything downstream (the study
aggregation, the reports) reads these files alone, so :func:`build_run_dataset` checks every
name and shape before anything is written: a mistake shows up as a clear ``ValueError`` at
the end of the run that made it, not as a puzzling figure weeks later.

Files are written atomically (:func:`atomic_write`): a temporary file in the same folder is
written, flushed to disk and renamed into place, so a run killed mid-write never leaves a
half file under the final name, and the study runner can trust that a file that opens with
``status == "complete"`` (:func:`run_file_status`) need not be run again.
"""

from __future__ import annotations

import datetime as _dt
import functools
import importlib.metadata
import json
import math
import os
import secrets
import subprocess
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

import netCDF4
import numpy as np
import xarray as xr

from ..data import package_folder

from sphflow import __version__ as _SPHFLOW_VERSION
from sphflow.diagnostics.classify import FLOW_CLASSES, UNSTABLE, class_name

#: Kinds of cross-section, in the order they appear along the pipe.
SECTION_KINDS = ("gauge", "upstream", "bend", "downstream")
#: Walls of a cross-section; "outer" is the wall away from the bend centre.
SIDES = ("inner", "outer")
#: Variables a file must hold to count as complete.
REQUIRED_VARIABLES = ("time", "surface_elevation", "flow_class", "beta", "xi")
#: What a run measured, stored as the ``run_kind`` attribute: a conduit run (this module's
#: schema; a file without the attribute is one) or the reference paper's 2D inflow test
#: (sphflow.io.inflow_runfile). Each kind has its own variables to be complete.
CONDUIT, INFLOW_2D = "conduit", "inflow_2d"
REQUIRED_BY_KIND = {CONDUIT: REQUIRED_VARIABLES,
                    INFLOW_2D: ("time", "bouncing", "depth", "mean_bouncing", "snapshot_x")}
#: Allowed values of the ``status`` attribute; only "complete" files are final.
RUN_STATUSES = ("complete", "failed")
CONVENTIONS = "CF-1.10, ACDD-1.3"
#: zlib level for float variables: level 4 gets most of the gain of 9 at a fraction of the time.
COMPLEVEL = 4

# name -> (dims, units, long_name)
SERIES: dict[str, tuple[tuple[str, ...], str, str]] = {
    "surface_elevation": (("time", "section", "side"), "m",
                          "free-surface elevation at the wall above the local invert (NaN when dry)"),
    "crown_wetted": (("time", "section"), "1", "crown wetted (1) or dry (0)"),
    "gauge_depth": (("time",), "m", "flow depth at the gauge section"),
    "inflow_discharge": (("time",), "m3 s-1", "discharge through the inflow section"),
    "outflow_discharge": (("time",), "m3 s-1", "discharge through the outflow section"),
    "specific_energy": (("time", "section"), "m", "specific energy of the cross-section"),
    "active_particles": (("time",), "1", "number of active fluid particles"),
    "leaked_particles": (("time",), "1",
                         "cumulative number of fluid particles lost through walls or by bad density"),
    "max_density_deviation": (("time",), "1", "maximum of |rho/rho0 - 1| over the fluid"),
    "dry_arc_dp": (("time", "section"), "1",
                   "largest dry arc of the wall band along the wall, in dp (pi D / dp when the band is empty)"),
}
#: Series the caller must supply; the others are written as all-NaN when not measured.
REQUIRED_SERIES = ("surface_elevation",)

MEANS: dict[str, tuple[tuple[str, ...], str, str]] = {
    "mean_surface_elevation": (("section", "side"), "m",
                               "steady-window mean of surface_elevation (NaN without a steady window)"),
    "mean_specific_energy": (("section",), "m",
                             "steady-window mean of specific_energy (NaN without a steady window)"),
}

# name -> (units, long_name); flow_class is int8, the others float64
RESULTS: dict[str, tuple[str, str]] = {
    "flow_class": ("1", "flow type in the bend"),
    "beta": ("degree", "the reference paper's beta: equal to beta_invert (files written before beta_invert "
                       "existed hold the angle where the crown was first wetted within 20 deg of it)"),
    "beta_crown": ("degree", "first bend angle where the outer-wall elevation reaches the crown (NaN if never)"),
    "beta_invert": ("degree", "first bend angle at or after beta_crown where the wetted perimeter closes: the "
                              "wave that crossed the crown reaches the invert on the inner side (NaN if never)"),
    "xi": ("1", "bend loss coefficient (the paper's Eq. 11)"),
    "xi_std_error": ("1", "standard error of xi: batch means over the steady window, 4 batches (NaN where xi is, "
                          "or with fewer than 8 samples)"),
    "cv_rmse": ("1", "CV(RMSE) of the surface profile against the reference (the paper's Eq. 13)"),
    "steady_from": ("s", "start of the steady window (NaN if never steady)"),
    "gauge_depth_mean": ("m", "achieved gauge depth (steady-window mean)"),
    "discharge_mean": ("m3 s-1", "achieved inflow discharge (steady-window mean)"),
    "h0_over_D_achieved": ("1", "achieved relative depth: gauge_depth_mean / D"),
    "froude_achieved": ("1", "achieved Fr0 = discharge_mean / sqrt(g D gauge_depth_mean^4)"),
    "gauge_met": ("1", "1 if |gauge_depth_mean / h0 - 1| <= scene.gauge_tolerance, 0 if not, NaN if unknown"),
}
FLOAT_RESULTS = tuple(name for name in RESULTS if name != "flow_class")

# name -> (units, long_name) of the coordinates
COORDINATES: dict[str, tuple[str, str]] = {
    "time": ("s", "simulated time of the sample"),
    "section": ("1", "section index, ordered by arc length s"),
    "s": ("m", "arc length along the centreline from the bend start (negative upstream)"),
    "theta": ("degree", "angle from the bend start (NaN outside the bend)"),
    "section_kind": ("1", "kind of section: " + ", ".join(SECTION_KINDS)),
    "side": ("1", "wall of the section: inner (towards the bend centre) or outer"),
}

#: Attributes the caller must give; the rest of the schema's attributes have defaults.
REQUIRED_ATTRS = ("run_id", "parameters", "status", "wall_time_s", "steps", "particles",
                  "particle_steps", "simulated_time_s")
_INT_ATTRS = ("steps", "particles", "particle_steps")
_FLOAT_ATTRS = ("wall_time_s", "simulated_time_s", "particle_steps_per_second")
_JSON_ATTRS = ("parameters", "classification_evidence")
#: Order of the schema's attributes in the file (extra caller attributes follow).
_ATTR_ORDER = ("Conventions", "title", "summary", "date_created", "history", "run_id", "status",
               "failure_reason", "parameters", "classification_evidence", "sphflow_version",
               "numba_version", "numpy_version", "xarray_version", "git_commit", "wall_time_s",
               "steps", "particles", "particle_steps", "particle_steps_per_second",
               "simulated_time_s")


# --------------------------------------------------------------------------- building


#: The particles of chosen sections at the end of the run (cross-section pictures), along
#: dimension ``snapshot_particle``: name -> (units, long_name).
SNAPSHOT: dict[str, tuple[str, str]] = {
    "snapshot_section": ("1", "section index of the particle"),
    "snapshot_eta": ("m", "horizontal offset from the centreline, positive towards the bend centre"),
    "snapshot_zeta": ("m", "height above the local invert"),
    "snapshot_u": ("m s-1", "velocity along the centreline"),
}


def build_run_dataset(*, time, s, theta_deg, section_kind, series: Mapping[str, Any],
                      means: Mapping[str, Any], results: Mapping[str, Any],
                      attrs: Mapping[str, Any], snapshot: Mapping[str, Any] | None = None) -> xr.Dataset:
    """Assemble and check a run dataset that follows docs/run_file_schema.md.

    ``series`` holds the time series (``surface_elevation`` required, any other one absent
    is written as all-NaN with a ``comment``), ``means`` the steady-window means (absent =
    NaN), ``results`` the scalars (``flow_class`` required, absent floats = NaN), ``attrs``
    the global attributes (see :data:`REQUIRED_ATTRS`; defaults are filled for the rest).
    Works for runs that failed early: zero time samples and all-NaN results are fine.
    """
    t = _time_axis(time)
    s_arr, theta, kinds = _section_axes(s, theta_deg, section_kind)
    sizes = {"time": t.size, "section": s_arr.size, "side": len(SIDES)}
    data_vars = {}
    data_vars.update(_array_vars("series", series, SERIES, REQUIRED_SERIES, sizes))
    data_vars.update(_array_vars("means", means, MEANS, (), sizes))
    data_vars.update(_result_vars(results))
    coords = {
        "time": ("time", t),
        "section": ("section", np.arange(s_arr.size, dtype=np.int32)),
        "s": ("section", s_arr),
        "theta": ("section", theta),
        "section_kind": ("section", kinds),
        "side": ("side", np.array(SIDES, dtype=str)),
    }
    if snapshot is not None:
        data_vars.update(_snapshot_vars(snapshot, s_arr.size))
    ds = xr.Dataset(data_vars, coords=coords, attrs=_global_attrs(attrs))
    for name, (units, long_name) in COORDINATES.items():
        ds[name].attrs.update(units=units, long_name=long_name)
    return ds


def _snapshot_vars(snapshot: Mapping[str, Any], n_sections: int) -> dict:
    """The end-of-run section particles: four arrays of one length, sections in range."""
    unknown = sorted(set(snapshot) - set(SNAPSHOT))
    missing = sorted(set(SNAPSHOT) - set(snapshot))
    if unknown or missing:
        raise ValueError(f"snapshot: unknown {unknown}, missing {missing}; expected {list(SNAPSHOT)}")
    arrays = {name: _as_float(f"snapshot[{name!r}]", snapshot[name]) for name in SNAPSHOT}
    lengths = {a.shape for a in arrays.values()}
    if len(lengths) != 1 or len(next(iter(lengths))) != 1:
        raise ValueError(f"snapshot arrays must be 1-D and of one length; got shapes {sorted(lengths)}")
    sec = arrays["snapshot_section"]
    if sec.size and (sec.min() < 0 or sec.max() >= n_sections or not np.all(sec == np.round(sec))):
        raise ValueError(f"snapshot_section must hold section indices 0..{n_sections - 1}")
    out = {}
    for name, (units, long_name) in SNAPSHOT.items():
        values = arrays[name].astype(np.int32) if name == "snapshot_section" else arrays[name]
        out[name] = (("snapshot_particle",), values, {"units": units, "long_name": long_name})
    return out


def _time_axis(time) -> np.ndarray:
    """Sample times must be finite and strictly increasing: the reports plot against them."""
    t = _as_float("time", time)
    if t.ndim != 1:
        raise ValueError(f"time has shape {t.shape}; expected a 1-D array (time,)")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"time holds non-finite values at indices {np.flatnonzero(~np.isfinite(t)).tolist()}")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        bad = np.flatnonzero(np.diff(t) <= 0).tolist()
        raise ValueError(f"time must be strictly increasing; it is not after indices {bad}")
    return t


def _section_axes(s, theta_deg, section_kind):
    """Check the section coordinates against each other (the schema ties theta to the kind)."""
    s_arr = _as_float("s", s)
    if s_arr.ndim != 1:
        raise ValueError(f"s has shape {s_arr.shape}; expected a 1-D array (section,)")
    n = s_arr.size
    theta = _as_float("theta_deg", theta_deg)
    if theta.shape != (n,):
        raise ValueError(f"theta_deg has shape {theta.shape}; expected (section={n},)")
    kinds = np.asarray(section_kind, dtype=str)
    if kinds.shape != (n,):
        raise ValueError(f"section_kind has shape {kinds.shape}; expected (section={n},)")
    unknown = sorted(set(kinds.tolist()) - set(SECTION_KINDS))
    if unknown:
        raise ValueError(f"section_kind holds unknown kind(s) {unknown}; allowed {list(SECTION_KINDS)}")
    if not np.all(np.isfinite(s_arr)):
        raise ValueError(f"s holds non-finite values at sections {np.flatnonzero(~np.isfinite(s_arr)).tolist()}")
    if n > 1 and not np.all(np.diff(s_arr) > 0):
        raise ValueError("s must be strictly increasing: sections are indexed in order of arc length; "
                         f"it is not after sections {np.flatnonzero(np.diff(s_arr) <= 0).tolist()}")
    in_bend = kinds == "bend"
    bad = np.flatnonzero(in_bend & ~np.isfinite(theta)).tolist()
    if bad:
        raise ValueError(f"theta_deg must be finite at bend sections; it is not at sections {bad}")
    bad = np.flatnonzero(~in_bend & ~np.isnan(theta)).tolist()
    if bad:
        raise ValueError(f"theta_deg must be NaN outside the bend; it is not at sections {bad} "
                         f"(kinds {kinds[bad].tolist()})")
    return s_arr, theta, kinds


def _as_float(name: str, value) -> np.ndarray:
    try:
        return np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} cannot be read as an array of floats: {exc}") from None


def _array_vars(group: str, given: Mapping[str, Any], spec, required, sizes) -> dict:
    """Check names and shapes of one group of arrays; fill the optional absent ones with NaN."""
    unknown = sorted(set(given) - set(spec))
    if unknown:
        raise ValueError(f"{group}: unknown name(s) {unknown}; known: {list(spec)}")
    missing = [name for name in required if name not in given]
    if missing:
        raise ValueError(f"{group}: missing required {missing}")
    out = {}
    for name, (dims, units, long_name) in spec.items():
        expected = tuple(sizes[d] for d in dims)
        attrs = {"units": units, "long_name": long_name}
        if name in given:
            arr = _as_float(f"{group}[{name!r}]", given[name])
            if arr.shape != expected:
                wanted = ", ".join(f"{d}={k}" for d, k in zip(dims, expected))
                raise ValueError(f"{group}[{name!r}] has shape {arr.shape}; expected ({wanted})")
        else:
            arr = np.full(expected, np.nan)
            attrs["comment"] = "not measured in this run (all NaN)"
        out[name] = (dims, arr, attrs)
    return out


def _result_vars(results: Mapping[str, Any]) -> dict:
    unknown = sorted(set(results) - set(RESULTS))
    if unknown:
        raise ValueError(f"results: unknown name(s) {unknown}; known: {list(RESULTS)}")
    if "flow_class" not in results:
        raise ValueError("results: missing required 'flow_class' (use 3 = unstable for a failed run)")
    out = {"flow_class": ((), np.int8(_flow_class(results["flow_class"])), flow_class_attrs())}
    for name in FLOAT_RESULTS:
        value = results.get(name, math.nan)
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"results[{name!r}] = {value!r} is not a number (use NaN when undetermined)") from None
        units, long_name = RESULTS[name]
        out[name] = ((), np.float64(value), {"units": units, "long_name": long_name})
    return out


def _flow_class(value) -> int:
    ok = isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
    if not ok and isinstance(value, (float, np.floating)) and float(value).is_integer():
        value, ok = int(value), True
    if not ok or not 0 <= int(value) < len(FLOW_CLASSES):
        raise ValueError(f"results['flow_class'] = {value!r} is not a flow class: allowed integers "
                         f"0..{len(FLOW_CLASSES) - 1} ({', '.join(FLOW_CLASSES)})")
    return int(value)


def flow_class_attrs() -> dict:
    """CF flag attributes of ``flow_class``; flag_values has the variable's own type (int8)."""
    units, long_name = RESULTS["flow_class"]
    return {"units": units, "long_name": long_name,
            "flag_values": np.arange(len(FLOW_CLASSES), dtype=np.int8),
            "flag_meanings": " ".join(FLOW_CLASSES)}


# --------------------------------------------------------------------------- attributes


def _global_attrs(attrs: Mapping[str, Any]) -> dict:
    """Check the caller's attributes and fill the provenance ones it did not give."""
    missing = [name for name in REQUIRED_ATTRS if name not in attrs]
    if missing:
        raise ValueError(f"attrs: missing required attribute(s) {missing}; required: {list(REQUIRED_ATTRS)}")
    out = {name: _attr_value(name, value) for name, value in attrs.items()}
    run_id = out["run_id"]
    if not isinstance(run_id, str) or not run_id:
        raise ValueError(f"attrs['run_id'] = {run_id!r}: expected a non-empty string")
    out.setdefault("failure_reason", "")
    out.setdefault("classification_evidence", "{}")
    _check_status(out["status"], out["failure_reason"])
    for name in _INT_ATTRS:
        if not isinstance(out[name], int) or out[name] < 0:
            raise ValueError(f"attrs[{name!r}] = {attrs[name]!r}: expected an integer >= 0")
    if "particle_steps_per_second" not in out:
        wall = out["wall_time_s"] if isinstance(out["wall_time_s"], (int, float)) else math.nan
        out["particle_steps_per_second"] = out["particle_steps"] / wall if wall > 0 else math.nan
    for name in _FLOAT_ATTRS:
        if not isinstance(out[name], (int, float)):
            raise ValueError(f"attrs[{name!r}] = {attrs[name]!r}: expected a number (NaN when unknown)")
        out[name] = float(out[name])
    now = _utc_now()
    defaults = {
        "Conventions": CONVENTIONS,
        "title": f"sphflow run {run_id}",
        "summary": _default_summary(out["parameters"]),
        "date_created": now,
        "history": f"{now} sphflow {_SPHFLOW_VERSION}: run {run_id} written by sphflow.io.runfile",
    }
    defaults.update(package_versions())
    defaults["git_commit"] = git_commit()
    for name, value in defaults.items():
        out.setdefault(name, value)
    ordered = {name: out[name] for name in _ATTR_ORDER if name in out}
    ordered.update((name, value) for name, value in out.items() if name not in ordered)
    return ordered


def _check_status(status, failure_reason) -> None:
    if status not in RUN_STATUSES:
        raise ValueError(f"attrs['status'] = {status!r}: allowed {list(RUN_STATUSES)}")
    if not isinstance(failure_reason, str):
        raise ValueError(f"attrs['failure_reason'] = {failure_reason!r}: expected a string")
    if status == "failed" and not failure_reason:
        raise ValueError("attrs['status'] = 'failed' needs a non-empty attrs['failure_reason']")


def _attr_value(name: str, value):
    """netCDF attributes hold strings, numbers and numeric arrays only; dicts become JSON."""
    if name in _JSON_ATTRS:
        return _json_attr(name, value)
    if isinstance(value, (bool, np.bool_)) or value is None:
        raise ValueError(f"attrs[{name!r}] = {value!r}: netCDF attributes cannot hold "
                         "booleans or None; use a number or a string")
    if isinstance(value, str):
        return value
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    if isinstance(value, Mapping):
        return _json_attr(name, value)
    if isinstance(value, (list, tuple, np.ndarray)):
        arr = np.asarray(value)
        if arr.ndim == 1 and arr.dtype.kind in "iuf":
            return arr
    raise ValueError(f"attrs[{name!r}] = {value!r}: expected a string, a number, "
                     "a 1-D numeric array or a dict (stored as JSON)")


def _json_attr(name: str, value) -> str:
    """Store a mapping as sorted, strict JSON; a string must already be a JSON object."""
    if isinstance(value, str):
        try:
            parsed = json.loads(value)
        except json.JSONDecodeError as exc:
            raise ValueError(f"attrs[{name!r}] is a string but not valid JSON: {exc}") from None
        if not isinstance(parsed, dict):
            raise ValueError(f"attrs[{name!r}] must be a JSON object, got {type(parsed).__name__}")
        return value
    if not isinstance(value, Mapping):
        raise ValueError(f"attrs[{name!r}] = {value!r}: expected a dict or a JSON object string")
    try:
        return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"attrs[{name!r}] cannot be stored as strict JSON: {exc}") from None


def _default_summary(parameters_json: str) -> str:
    scene = json.loads(parameters_json).get("scene", {})
    name = scene.get("name", "unknown") if isinstance(scene, dict) else "unknown"
    return (f"Weakly compressible SPH simulation (sphflow) of scene '{name}': free-surface "
            "elevation at both walls of each cross-section, crown contact, discharges, "
            "flow class, wave angle beta and bend loss coefficient xi.")


def _utc_now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def package_versions() -> dict[str, str]:
    """Versions of the packages that shape a run's numbers, for the file's provenance."""
    try:
        numba_version = importlib.metadata.version("numba")
    except importlib.metadata.PackageNotFoundError:
        numba_version = "not installed"
    return {"sphflow_version": _SPHFLOW_VERSION, "numba_version": numba_version,
            "numpy_version": np.__version__, "xarray_version": xr.__version__}


@functools.lru_cache(maxsize=8)
def git_commit(directory: str | os.PathLike | None = None) -> str:
    """``git rev-parse HEAD`` of the checkout holding ``directory`` (default: the installed package's
    folder, which an editable install keeps in its checkout).

    "unknown" when it is not a git checkout or git is missing. Cached: a study writes many
    files from one process, and the code does not change under a running process.
    """
    directory = Path(directory) if directory is not None else package_folder()
    try:
        done = subprocess.run(["git", "rev-parse", "HEAD"], cwd=directory, capture_output=True,
                              text=True, timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    commit = done.stdout.strip()
    if done.returncode != 0 or not commit:
        return "unknown"
    return commit


# --------------------------------------------------------------------------- writing


def atomic_write(path: str | os.PathLike, write: Callable[[Path], Any]) -> Path:
    """Call ``write(tmp)`` on a temporary file next to ``path``, fsync it, rename it into place.

    The temporary name starts with "." and ends with ".tmp" so that globbing for ``*.nc``
    never picks it up. On any failure (including KeyboardInterrupt) the temporary file is
    removed and a file already at ``path`` is left untouched. Creates the parent folder.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _create_temporary(path)
    try:
        write(tmp)
        _fsync_file(tmp)
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
        raise
    _fsync_directory(path.parent)
    return path


def _create_temporary(path: Path) -> Path:
    """Create an empty, unique temporary file; os.open with 0o666 lets the umask set the mode."""
    while True:
        tmp = path.with_name(f".{path.name}.{secrets.token_hex(6)}.tmp")
        try:
            fd = os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp


def _fsync_file(path: Path) -> None:
    with open(path, "rb+") as handle:
        os.fsync(handle.fileno())


def _fsync_directory(folder: Path) -> None:
    """Make the rename itself durable (POSIX); not every platform or file system allows it."""
    if os.name != "posix":
        return
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def compression_encoding(ds: xr.Dataset) -> dict:
    """zlib (level :data:`COMPLEVEL`, with shuffle) on every non-scalar float variable.

    Dimension coordinates get no ``_FillValue``: CF forbids missing values in them.
    """
    encoding = {}
    for name, var in ds.variables.items():
        if var.dtype.kind == "f" and var.ndim > 0:
            encoding[name] = {"zlib": True, "complevel": COMPLEVEL, "shuffle": True}
            if name in ds.dims:
                encoding[name]["_FillValue"] = None
    return encoding


def write_netcdf_atomic(ds: xr.Dataset, path: str | os.PathLike) -> Path:
    """Write ``ds`` as compressed netCDF4, atomically. Stale encodings (from a read) are dropped."""
    clean = ds.drop_encoding()
    encoding = compression_encoding(clean)
    return atomic_write(path, lambda tmp: clean.to_netcdf(tmp, engine="netcdf4", format="NETCDF4",
                                                          encoding=encoding))


def write_run_file(ds: xr.Dataset, path: str | os.PathLike) -> Path:
    """Write a run dataset (from :func:`build_run_dataset`, or of another kind) to ``path``."""
    kind = run_kind(ds.attrs)
    if kind not in REQUIRED_BY_KIND:
        raise ValueError(f"write_run_file: run_kind = {kind!r} is not one of {list(REQUIRED_BY_KIND)}")
    missing = [name for name in REQUIRED_BY_KIND[kind] if name not in ds.variables]
    if missing:
        raise ValueError(f"write_run_file: the dataset lacks required variable(s) {missing}")
    return write_netcdf_atomic(ds, path)


# --------------------------------------------------------------------------- reading


def run_kind(attrs: Mapping[str, Any]) -> str:
    """The ``run_kind`` attribute; files written before there were kinds are conduit runs."""
    return str(attrs.get("run_kind", CONDUIT))


def read_netcdf_loaded(path: str | os.PathLike) -> xr.Dataset:
    """Open, load everything into memory and close, so the file may be replaced afterwards."""
    with xr.open_dataset(path, engine="netcdf4", decode_timedelta=False) as ds:
        return ds.load()


def read_run_file(path: str | os.PathLike) -> xr.Dataset:
    """The run dataset at ``path``, fully in memory, with the file closed."""
    return read_netcdf_loaded(path)


def run_file_status(path: str | os.PathLike) -> tuple[str, str]:
    """("complete", ""), ("missing", reason) or ("corrupt", reason); never raises.

    Complete means: the file opens, holds the required variables of its ``run_kind``
    (:data:`REQUIRED_BY_KIND`; all readable) and has ``status == "complete"``. Anything else
    must be run again.
    """
    path = Path(path)
    try:
        if not path.exists():
            return "missing", f"no run file at {path}"
        if not path.is_file():
            return "corrupt", f"{path} is not a regular file"
        return _inspect(path)
    except Exception as exc:  # a bad file must never stop a study
        return "corrupt", f"{path} cannot be read: {type(exc).__name__}: {exc}"


#: Cost attributes of a run (:data:`REQUIRED_ATTRS`, plus the rate), as its summary holds them.
COST_ATTRS = ("wall_time_s", "steps", "particles", "particle_steps", "particle_steps_per_second",
              "simulated_time_s")
#: Provenance attributes a summary carries: the schema's, and the optional ``reference`` (the
#: measured profile a run was compared with) and ``reference_profile`` (its file).
PROVENANCE_ATTRS = ("title", "date_created", "sphflow_version", "numba_version", "numpy_version",
                    "xarray_version", "git_commit", "reference", "reference_profile")


@dataclass(frozen=True)
class RunSummary:
    """What one run file says about its run, without its arrays (:func:`read_summary`).

    Everything a reader of run files needs but the report's profiles: the sweep's decision
    whether to run it again, the study file's row, the report's tables. Units are the file's:
    SI, angles (``beta``, ``beta_crown``, ``beta_invert``) in degrees.
    """

    path: Path
    run_id: str
    """The ``run_id`` attribute (the config identity, sphflow.config.run_id); the file's stem
    when the attribute is missing."""
    run_kind: str
    """:data:`CONDUIT` or :data:`INFLOW_2D` (:func:`run_kind`)."""
    complete: bool
    """The schema's rule (:func:`run_file_status`): the kind's required variables are there and
    readable and ``status == "complete"``. Only complete files are final."""
    problem: str
    """Why the file is not complete ('' when it is), in the words of :func:`run_file_status`."""
    status: str
    """The ``status`` attribute ("complete" or "failed"; '' when missing)."""
    failure_reason: str
    """Why the run failed or was classified unstable ('' when none)."""
    parameters: dict
    """The resolved configuration the run was made with (sphflow.config.to_dict), nested."""
    results: dict
    """The scalar results of its kind: for a conduit run every name of :data:`RESULTS`
    (``flow_class`` an int, the others floats; NaN for a name the file predates, which
    :attr:`absent` lists); for another kind its scalar variables."""
    costs: dict
    """:data:`COST_ATTRS` (NaN when missing)."""
    provenance: dict
    """:data:`PROVENANCE_ATTRS` (strings, '' when missing)."""
    absent: tuple[str, ...] = field(default=())
    """Results of its kind that the file does not hold (written before they existed)."""

    @property
    def flow_class(self) -> int | None:
        """The flow class code (sphflow.diagnostics.classify); a 2D inflow test has none and
        counts as unstable when it failed numerically, else None."""
        if self.run_kind == INFLOW_2D:
            return UNSTABLE if self.results.get("numerically_failed") else None
        value = self.results.get("flow_class")
        return int(value) if class_name(value) in FLOW_CLASSES else None

    @property
    def gauge_met(self) -> bool:
        """Whether a conduit run's achieved gauge depth met its tolerance (``gauge_met`` = 1). A
        file written before ``gauge_met`` existed counts as having met it (it cannot say); one
        that holds NaN (no steady gauge depth) has not shown that it did."""
        return "gauge_met" in self.absent or self.results.get("gauge_met") == 1.0


def read_summary(path: str | os.PathLike) -> RunSummary:
    """The :class:`RunSummary` of the run file at ``path``; reads scalars and attributes only.

    Raises ``FileNotFoundError`` for a missing file and ``OSError`` for one that does not open
    as netCDF4; a file that opens but is incomplete (status "failed", a required variable
    missing) is summarised with ``complete = False`` and its ``problem``. An unreadable
    ``parameters`` attribute raises ``ValueError``: without it nothing says what the run was.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no run file at {path}")
    with netCDF4.Dataset(path, "r") as nc:
        nc.set_auto_mask(False)  # a NaN is the fill value: masked, it would read as 0
        state, problem = _completeness(nc, path)
        attrs = {name: nc.getncattr(name) for name in nc.ncattrs()}
        kind = run_kind(attrs)
        names = RESULTS if kind == CONDUIT else [name for name, var in nc.variables.items() if var.ndim == 0]
        results, absent = {}, []
        for name in names:
            if name in nc.variables and nc.variables[name].ndim == 0:
                value = nc.variables[name][...].item()
                results[name] = int(value) if name == "flow_class" else value
            else:
                results[name] = math.nan
                absent.append(name)
    try:
        parameters = json.loads(attrs.get("parameters", "{}") or "{}")
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: its parameters attribute is not valid JSON: {exc}") from None
    if not isinstance(parameters, dict):
        raise ValueError(f"{path}: its parameters attribute is not a JSON object")
    costs = {name: _number(attrs.get(name)) for name in COST_ATTRS}
    provenance = {name: str(attrs.get(name, "")) for name in PROVENANCE_ATTRS}
    return RunSummary(path=path, run_id=str(attrs.get("run_id", path.stem)), run_kind=kind,
                      complete=state == "complete", problem=problem, status=str(attrs.get("status", "")),
                      failure_reason=str(attrs.get("failure_reason", "")), parameters=parameters,
                      results=results, costs=costs, provenance=provenance, absent=tuple(absent))


def _number(value) -> float:
    """An attribute as a number; NaN when missing or not numeric."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return value
    return math.nan


def read_gauge_met(path: str | os.PathLike) -> bool:
    """:attr:`RunSummary.gauge_met` of the file at ``path``; a file that cannot be read counts
    as having met it (it cannot say otherwise)."""
    try:
        return read_summary(path).gauge_met
    except (OSError, ValueError):
        return True


def _inspect(path: Path) -> tuple[str, str]:
    try:
        nc = netCDF4.Dataset(path, "r")
    except Exception as exc:
        return "corrupt", f"{path} does not open as netCDF4: {exc}"
    try:
        return _completeness(nc, path)
    finally:
        nc.close()


def _completeness(nc: netCDF4.Dataset, path: Path) -> tuple[str, str]:
    """("complete", "") or ("corrupt", why) for an open run file (the rule of :func:`run_file_status`)."""
    kind = run_kind({name: nc.getncattr(name) for name in nc.ncattrs()})
    if kind not in REQUIRED_BY_KIND:
        return "corrupt", f"{path} has run_kind {kind!r}, not one of {list(REQUIRED_BY_KIND)}"
    required = REQUIRED_BY_KIND[kind]
    missing = [name for name in required if name not in nc.variables]
    if missing:
        return "corrupt", f"{path} lacks required variable(s) {missing}"
    for name in required:
        try:
            nc.variables[name][...]  # reading proves the data chunks are intact
        except Exception as exc:  # a damaged chunk makes the file incomplete, not the reader fail
            return "corrupt", f"{path} cannot be read: {type(exc).__name__}: {exc}"
    status = nc.getncattr("status") if "status" in nc.ncattrs() else None
    if status != "complete":
        reason = nc.getncattr("failure_reason") if "failure_reason" in nc.ncattrs() else ""
        detail = f": {reason}" if reason else ""
        return "corrupt", f"{path} has status {status!r}, not 'complete'{detail}"
    return "complete", ""


__all__ = [
    "SECTION_KINDS",
    "SIDES",
    "REQUIRED_VARIABLES",
    "CONDUIT",
    "INFLOW_2D",
    "REQUIRED_BY_KIND",
    "run_kind",
    "RUN_STATUSES",
    "CONVENTIONS",
    "COMPLEVEL",
    "SERIES",
    "SNAPSHOT",
    "REQUIRED_SERIES",
    "MEANS",
    "RESULTS",
    "FLOAT_RESULTS",
    "REQUIRED_ATTRS",
    "build_run_dataset",
    "flow_class_attrs",
    "package_versions",
    "git_commit",
    "atomic_write",
    "compression_encoding",
    "write_netcdf_atomic",
    "write_run_file",
    "read_netcdf_loaded",
    "read_run_file",
    "run_file_status",
    "COST_ATTRS",
    "PROVENANCE_ATTRS",
    "RunSummary",
    "read_summary",
    "read_gauge_met",
]
