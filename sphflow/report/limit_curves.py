"""Limit curves for the onset of helical flow in pipe bends, loaded from data files.

The reference paper (its Fig. 14) compares its SPH onset boundary with regression curves derived from
experiments. Those curves are data, not code: each lives in a TOML file under
``sphflow/data/curves/`` (shipped with the package) together with the citation it comes from, so that a curve is never
drawn without its source and nobody has to edit Python to add one.

File format (one curve per file)::

    [curve]
    name = "Kolarevic et al. (2015)"          # legend label
    citation = "Kolarevic, M., ... J. Hydraul. Res. 53(1)."
    doi = "10.1080/00221686.2014.932856"     # optional
    kind = "formula"                          # "formula" | "points" | "screening"
    notes = "what the curve is, its range of validity and geometry"
    R_over_D = 3.0                            # optional: bend geometry the curve was fitted for
    Theta_deg = 45.0                          # optional

    [formula]                                 # kind = "formula"
    family = "polynomial"                     # or "power_law"
    coefficients = [c0, c1, c2]               # polynomial: Fr0 = c0 + c1 x + c2 x^2 + ..., x = h0/D
    # power_law: a = ..., b = ...            # Fr0 = a * x**b
    h0_over_D_range = [0.3, 0.8]              # where the regression holds; never extrapolated

    [points]                                  # kind = "points"
    h0_over_D = [0.3, 0.4, ...]
    Fr0 = [3.1, 2.8, ...]

    [screening]                               # kind = "screening"
    h0_over_D_range = [0.3, 0.8]
    samples = 51

Only the two documented formula families exist; coefficients are numbers read as data and
nothing in a file is ever evaluated as code. An empty ``coefficients`` list or empty point
arrays mean "citation known, data not yet entered": the curve loads, ``has_data`` is False
and figures say it is not drawn. ``kind = "screening"`` is the analytic Knapp-Ippen estimate
of :func:`sphflow.hydraulics.screening_onset_froude`, evaluated for the bend geometry of the
runs being plotted (it needs D, R and Theta, see :meth:`LimitCurve.evaluate`).

Every problem raises :class:`CurveFileError` naming the file, the key and what is wrong.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from .. import hydraulics

KINDS = ("formula", "points", "screening")
FAMILIES = ("polynomial", "power_law")


class CurveFileError(ValueError):
    """A limit-curve file is malformed; the message names the file, the key and the problem."""


@dataclass(frozen=True)
class BendGeometry:
    """The bend a curve is evaluated for: pipe diameter D [m], centreline radius R [m],
    deflection angle Theta [degree]."""

    D: float
    R: float
    Theta_deg: float

    def label(self) -> str:
        return f"R/D = {self.R / self.D:.3g}, Θ = {self.Theta_deg:.3g}°"


@dataclass(frozen=True)
class LimitCurve:
    """One onset curve and where it comes from.

    ``coefficients`` (polynomial), ``a``/``b`` (power law) or ``h0_over_D``/``fr0`` (points)
    hold the data; ``x_range`` is where a formula or the screening estimate is evaluated.
    """

    name: str
    citation: str
    kind: str
    notes: str
    path: Path
    doi: str = ""
    family: str = ""
    coefficients: tuple[float, ...] = ()
    a: float = math.nan
    b: float = math.nan
    x_range: tuple[float, float] = (math.nan, math.nan)
    samples: int = 51
    h0_over_D: tuple[float, ...] = ()
    fr0: tuple[float, ...] = ()
    R_over_D: float = math.nan
    Theta_deg: float = math.nan
    extra: dict = field(default_factory=dict)

    @property
    def has_data(self) -> bool:
        """False for a curve whose citation is known but whose data has not been entered."""
        if self.kind == "screening":
            return True
        if self.kind == "points":
            return len(self.h0_over_D) > 0
        if self.family == "polynomial":
            return len(self.coefficients) > 0
        return math.isfinite(self.a) and math.isfinite(self.b)

    @property
    def missing_reason(self) -> str:
        """Why the curve is not drawn ('' when it has data)."""
        if self.has_data:
            return ""
        return f"not drawn: its data is not filled in yet ({self.path.name})"

    def legend_label(self) -> str:
        label = self.name
        if self.kind == "screening":
            label += " (analytic approximation)"
        return label

    def evaluate(self, geometry: BendGeometry | None = None, g: float = hydraulics.GRAVITY):
        """Curve points ``(h0_over_D, Fr0)`` as float arrays, or None when there is no data.

        Formulas are sampled on ``samples`` points of their stated range only. The screening
        curve needs the bend ``geometry``; without one it returns None. Screening values that
        are NaN (the estimate predicts crown contact for every supercritical Fr0, or none up to
        its search limit) are kept as NaN so that a plotted line shows the gap.
        """
        if not self.has_data:
            return None
        if self.kind == "points":
            x = np.asarray(self.h0_over_D, dtype=float)
            y = np.asarray(self.fr0, dtype=float)
            order = np.argsort(x, kind="stable")
            return x[order], y[order]
        x = np.linspace(self.x_range[0], self.x_range[1], self.samples)
        if self.kind == "formula":
            if self.family == "polynomial":
                y = np.polynomial.polynomial.polyval(x, np.asarray(self.coefficients, dtype=float))
            else:
                y = self.a * x**self.b
            return x, y
        if geometry is None:
            return None
        theta = math.radians(geometry.Theta_deg)
        y = np.array([hydraulics.screening_onset_froude(geometry.D, xi, geometry.R, theta, g=g) for xi in x])
        return x, y


# --------------------------------------------------------------------------- parsing


def _err(path: Path, key: str, problem: str) -> CurveFileError:
    return CurveFileError(f"{path}: {key}: {problem}")


def _string(path: Path, table: dict, key: str, where: str, required: bool = True) -> str:
    if key not in table:
        if required:
            raise _err(path, f"{where}.{key}", "missing (required)")
        return ""
    value = table[key]
    if not isinstance(value, str):
        raise _err(path, f"{where}.{key}", f"expected a string, got {value!r}")
    if required and not value.strip():
        raise _err(path, f"{where}.{key}", "must not be empty")
    return value


def _number(path: Path, value, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise _err(path, key, f"expected a finite number, got {value!r}")
    return float(value)


def _numbers(path: Path, table: dict, key: str, where: str) -> tuple[float, ...]:
    if key not in table:
        raise _err(path, f"{where}.{key}", "missing (required; use [] while the data is not filled in)")
    value = table[key]
    if not isinstance(value, list):
        raise _err(path, f"{where}.{key}", f"expected a list of numbers, got {value!r}")
    return tuple(_number(path, v, f"{where}.{key}[{i}]") for i, v in enumerate(value))


def _range(path: Path, table: dict, where: str, required: bool) -> tuple[float, float]:
    key = "h0_over_D_range"
    if key not in table:
        if required:
            raise _err(path, f"{where}.{key}", "missing (required: the h0/D range the curve holds for)")
        return (math.nan, math.nan)
    lo_hi = _numbers(path, table, key, where)
    if len(lo_hi) != 2 or not 0 < lo_hi[0] < lo_hi[1] < 1:
        raise _err(path, f"{where}.{key}", f"expected [lo, hi] with 0 < lo < hi < 1, got {list(lo_hi)}")
    return lo_hi


def _check_known(path: Path, table: dict, where: str, known: Sequence[str]) -> None:
    unknown = sorted(set(table) - set(known))
    if unknown:
        raise _err(path, where, f"unknown key(s) {', '.join(unknown)}; known: {', '.join(known)}")


def _table(path: Path, data: dict, key: str) -> dict:
    table = data.get(key)
    if not isinstance(table, dict):
        raise _err(path, f"[{key}]", "missing table (required for this kind)")
    return table


def _formula(path: Path, data: dict) -> dict:
    table = _table(path, data, "formula")
    family = _string(path, table, "family", "formula")
    if family not in FAMILIES:
        raise _err(path, "formula.family", f"{family!r} is not a known family; known: {', '.join(FAMILIES)}")
    if family == "polynomial":
        _check_known(path, table, "[formula]", ("family", "coefficients", "h0_over_D_range"))
        coefficients = _numbers(path, table, "coefficients", "formula")
        x_range = _range(path, table, "formula", required=bool(coefficients))
        return {"family": family, "coefficients": coefficients, "x_range": x_range}
    _check_known(path, table, "[formula]", ("family", "a", "b", "h0_over_D_range"))
    present = [k for k in ("a", "b") if k in table]
    if len(present) == 1:
        missing = "b" if present == ["a"] else "a"
        raise _err(path, f"formula.{missing}", "missing (a power law needs both a and b, or neither while "
                                               "the data is not filled in)")
    a = _number(path, table["a"], "formula.a") if present else math.nan
    b = _number(path, table["b"], "formula.b") if present else math.nan
    x_range = _range(path, table, "formula", required=bool(present))
    return {"family": family, "a": a, "b": b, "x_range": x_range}


def _points(path: Path, data: dict) -> dict:
    table = _table(path, data, "points")
    _check_known(path, table, "[points]", ("h0_over_D", "Fr0"))
    x = _numbers(path, table, "h0_over_D", "points")
    y = _numbers(path, table, "Fr0", "points")
    if len(x) != len(y):
        raise _err(path, "points", f"h0_over_D has {len(x)} values but Fr0 has {len(y)}; they must pair up")
    for i, (xi, yi) in enumerate(zip(x, y)):
        if not 0 < xi < 1:
            raise _err(path, f"points.h0_over_D[{i}]", f"{xi} is out of range: need 0 < h0/D < 1")
        if yi <= 0:
            raise _err(path, f"points.Fr0[{i}]", f"{yi} is out of range: need Fr0 > 0")
    return {"h0_over_D": x, "fr0": y}


def _screening(path: Path, data: dict) -> dict:
    table = _table(path, data, "screening")
    _check_known(path, table, "[screening]", ("h0_over_D_range", "samples"))
    x_range = _range(path, table, "screening", required=True)
    samples = table.get("samples", 51)
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 2:
        raise _err(path, "screening.samples", f"expected an integer >= 2, got {samples!r}")
    return {"x_range": x_range, "samples": samples}


_CURVE_KEYS = ("name", "citation", "doi", "kind", "notes", "R_over_D", "Theta_deg")


def load_curve(path: str | Path) -> LimitCurve:
    """Read and validate one curve file (see the module docstring for the format)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as err:
        raise CurveFileError(f"{path}: not valid TOML: {err}") from None
    curve = data.get("curve")
    if not isinstance(curve, dict):
        raise _err(path, "[curve]", "missing table (required)")
    _check_known(path, curve, "[curve]", _CURVE_KEYS)
    unknown_tables = sorted(set(data) - {"curve", "formula", "points", "screening"})
    if unknown_tables:
        raise _err(path, "tables", f"unknown table(s) {', '.join(unknown_tables)}; "
                                   "known: curve, formula, points, screening")
    kind = _string(path, curve, "kind", "curve")
    if kind not in KINDS:
        raise _err(path, "curve.kind", f"{kind!r} is not a known kind; known: {', '.join(KINDS)}")
    fields_ = {
        "name": _string(path, curve, "name", "curve"),
        "citation": _string(path, curve, "citation", "curve"),
        "doi": _string(path, curve, "doi", "curve", required=False),
        "notes": _string(path, curve, "notes", "curve"),
        "kind": kind,
        "path": path,
    }
    for key in ("R_over_D", "Theta_deg"):
        if key in curve:
            fields_[key] = _number(path, curve[key], f"curve.{key}")
    fields_.update({"formula": _formula, "points": _points, "screening": _screening}[kind](path, data))
    return LimitCurve(**fields_)


def load_curves(folder: str | Path) -> list[LimitCurve]:
    """All ``*.toml`` curves of a folder, sorted by file name. A missing folder is an error."""
    folder = Path(folder)
    if not folder.is_dir():
        raise CurveFileError(f"{folder}: limit-curve folder does not exist")
    return [load_curve(p) for p in sorted(folder.glob("*.toml"))]


__all__ = ["KINDS", "FAMILIES", "CurveFileError", "BendGeometry", "LimitCurve", "load_curve", "load_curves"]
