"""CV(RMSE) of the inner-wall surface profile (the reference paper's Eq. 13), and which profile it is against.

The reference paper compares the SPH inner-wall elevation at 8 bend cross-sections with the measured
one::

    CV(RMSE) = sqrt( sum_i (z_i - z_ref,i)^2 / n ) / ( sum_i z_ref,i / n ),   n = 8

Here ``n`` is the number of ``bend`` sections in the run file (8 in the reference paper's layout).

The reference, per case (same h0/D and Fr0):

* **measurement** when a run file's ``reference`` attribute says so (contains "measure"):
  the stored ``cv_rmse`` is used; where it is NaN and ``reference_profile`` names a
  ``theta_deg,z_m`` CSV, CV(RMSE) is computed against that CSV interpolated by theta;
* otherwise **the finest complete run** of the case (smallest ``numerics.dp``; among equals
  the smallest ``numerics.alpha``): runs with a NaN stored ``cv_rmse`` get CV(RMSE) of their
  steady ``mean_surface_elevation`` against its profile, interpolated by theta. The
  reference run itself scores 0 by construction (``Accuracy.reference_run`` names it, so
  that a chart draws it as the reference, not as a result). A case run at one spacing only
  (the alpha study) is measured against its smallest alpha *at the same spacing*, and the
  caption says so: that is the change the numerics make, not an error against the flow;
  "finest" is said only where the runs differ in spacing. Among equals the run at the
  study's own base setting is the reference (a stability study at one spacing is measured
  against its baseline, and says so). A case with a single run has no reference and stays
  missing.

Unstable runs (flow class 3) get no CV(RMSE) and never serve as the reference: their
profiles are not results. This reads stored profiles only; nothing is simulated or
re-diagnosed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ..diagnostics.classify import UNSTABLE
from ..diagnostics.loss import cv_rmse, profile_cv_rmse
from .collect import StudyResults
from .profiles import bend_profile, read_reference_profile, reference_profile_path


def cv_rmse_against(theta: np.ndarray, z: np.ndarray, ref_theta: np.ndarray, ref_z: np.ndarray):
    """(CV(RMSE), reason) of a run's inner-wall profile (theta, z) against a reference one.

    The paper's Eq. 13 at the reference's valid points, the run read there by the runner's own
    :func:`sphflow.diagnostics.loss.profile_cv_rmse`, so a run file and a report agree.
    """
    if theta.size == 0:
        return math.nan, "run file has no bend sections with a steady mean profile"
    ok = np.isfinite(ref_theta) & np.isfinite(ref_z)
    if ok.sum() < 2:
        return math.nan, "reference profile has fewer than 2 valid points"
    return profile_cv_rmse("theta_deg", ref_theta[ok], ref_z[ok], theta, theta, z)


@dataclass
class Accuracy:
    """CV(RMSE) per run of one study, where it came from, and the reference it is against."""

    cv: pd.Series
    source: pd.Series
    reason: pd.Series
    reference: dict = field(default_factory=dict)  # case -> caption text
    reference_kind: dict = field(default_factory=dict)
    """case -> "measurement", "stored", "finest run", "same spacing" (an α study) or "none"."""
    reference_run: dict = field(default_factory=dict)
    """case -> run_id of the run that is the reference (CV(RMSE) 0 by construction), where one is."""

    def reference_runs(self) -> set[str]:
        """The runs whose CV(RMSE) is 0 because they are the reference, not because they are right."""
        return set(self.reference_run.values())

    def caption(self) -> str:
        """'Reference profile: ...' naming every case's reference."""
        parts = [f"{case}: {text}" if len(self.reference) > 1 else text for case, text in self.reference.items()]
        return "Reference profile: " + ("; ".join(parts) if parts else "none") + "."


def _says_measurement(value) -> bool:
    return isinstance(value, str) and "measure" in value.lower()


def finest_run(group: pd.DataFrame, datasets: dict, base: dict | None = None) -> str | None:
    """run_id of the finest complete run with a profile (smallest dp, then smallest alpha, then the
    one that differs from ``base``, the study's own base setting, in the fewest parameters)."""
    cand = group[(group["status"] == "complete") & (group["flow_class"] != UNSTABLE) & group["run_id"].isin(list(datasets))]
    if "numerics.dp" not in cand or cand.empty:
        return None
    keep = [rid for rid in cand["run_id"] if np.isfinite(bend_profile(datasets[rid], "inner")[1]).any()]
    cand = cand[cand["run_id"].isin(keep)]
    if cand.empty:
        return None
    cand = cand.assign(_off_base=[_off_base(row, base or {}) for row in cand.to_dict("records")])
    sort = ["numerics.dp"] + (["numerics.alpha"] if "numerics.alpha" in cand else []) + ["_off_base"]
    return str(cand.sort_values(sort, kind="stable")["run_id"].iloc[0])


def _off_base(row: dict, base: dict) -> int:
    """How many of ``base``'s parameters ``row`` holds at another value."""
    off = 0
    for key, value in base.items():
        if key not in row:
            continue
        try:
            off += not np.isclose(float(row[key]), float(value), rtol=1e-9, atol=0.0)
        except (TypeError, ValueError):
            off += str(row[key]) != str(value)
    return off


def study_accuracy(study: StudyResults) -> Accuracy:
    """CV(RMSE) for every run of ``study`` following the module's reference rules."""
    table = study.table
    cv = table["cv_rmse"].astype(float).copy()
    source = pd.Series(np.where(np.isfinite(cv), "stored", ""), index=table.index, dtype=object)
    reason = pd.Series("", index=table.index, dtype=object)
    unstable = table["flow_class"] == UNSTABLE
    cv[unstable] = math.nan  # an unstable run's profile says nothing about accuracy
    source[unstable] = ""
    reason[unstable] = f"unstable run (flow class {UNSTABLE}): its profile is not used"
    acc = Accuracy(cv=cv, source=source, reason=reason)
    for case, group in table.groupby("flow_case", sort=False):
        if group["reference"].map(_says_measurement).any():
            text = next(v for v in group["reference"] if _says_measurement(v))
            acc.reference[case] = f"measurement ({text})" if text.strip().lower() != "measurement" else "measurement"
            acc.reference_kind[case] = "measurement"
            _fill_from_measurement(study, group, acc)
            continue
        if np.isfinite(cv[group.index][~unstable[group.index]]).all():
            acc.reference[case] = "as stored in the run files (cv_rmse); the reference attribute does not say " \
                                  "measurement"
            acc.reference_kind[case] = "stored"
            continue
        _fill_from_finest(study, case, group, acc)
    for rid in table.index:
        if not np.isfinite(acc.cv[rid]) and not acc.reason[rid]:
            acc.reason[rid] = "run not complete" if table.at[rid, "status"] != "complete" else "no reference"
    return acc


def _fill_from_measurement(study: StudyResults, group: pd.DataFrame, acc: Accuracy) -> None:
    for rid in group.index:
        if np.isfinite(acc.cv[rid]) or acc.reason[rid]:
            continue
        ds = study.datasets.get(rid)
        if ds is None:
            acc.reason[rid] = "run not complete"
            continue
        path = reference_profile_path(ds, group.at[rid, "path"], study.folder)
        if path is None:
            acc.reason[rid] = "cv_rmse is not stored in the run file and no reference_profile CSV is named"
            continue
        ref = read_reference_profile(path)
        if isinstance(ref, str):
            acc.reason[rid] = ref
            continue
        value, why = cv_rmse_against(*bend_profile(ds, "inner"), *ref)
        acc.cv[rid], acc.reason[rid] = value, why
        acc.source[rid] = "computed vs measured profile CSV" if np.isfinite(value) else ""


def _fill_from_finest(study: StudyResults, case: str, group: pd.DataFrame, acc: Accuracy) -> None:
    swept_base = {p: study.base[p] for p in study.swept if p in study.base}
    ref_id = finest_run(group, study.datasets, swept_base)
    complete = group[group["status"] == "complete"]
    if ref_id is None or len(complete) < 2:
        acc.reference[case] = "none (no measurement, and the case has a single run)"
        acc.reference_kind[case] = "none"
        for rid in group.index:
            if not np.isfinite(acc.cv[rid]) and not acc.reason[rid]:
                acc.reason[rid] = "no reference: no measurement and a single run of this case"
        return
    dp_mm = 1000 * float(group.at[ref_id, "numerics.dp"])
    alpha = group.at[ref_id, "numerics.alpha"] if "numerics.alpha" in group else math.nan
    one_spacing = complete["numerics.dp"].dropna().nunique() < 2
    others = [p for p in study.swept if p not in ("numerics.dp", "numerics.alpha")]
    if one_spacing and others:  # several settings at one spacing: the study's own base setting is the reference
        label = str(group.at[ref_id, "case"]) if "case" in group else ""
        alpha_txt = "base-setting"
        acc.reference[case] = (f"the study's base setting at the same spacing (Δp0 = {dp_mm:g} mm, run {ref_id}"
                               f"{', case ' + label if label else ''}), so CV(RMSE) measures how much each change "
                               "of the numerics moves the inner-wall profile, not the error against the flow; no "
                               "measurement in the run files")
        acc.reference_kind[case] = "base setting"
    elif one_spacing:  # the runs differ in α only, not in spacing: no run is "finer"
        alpha_txt = f"α = {float(alpha):g}" if np.isfinite(alpha) else "the smallest α"
        acc.reference[case] = (f"{alpha_txt} at the same spacing (Δp0 = {dp_mm:g} mm, run {ref_id}), so CV(RMSE) "
                               "measures how much the numerics change the inner-wall profile, not the error against "
                               "the flow; no measurement in the run files")
        acc.reference_kind[case] = "same spacing"
    else:
        alpha_txt = f", α = {float(alpha):g}" if np.isfinite(alpha) else ""
        acc.reference[case] = (f"the finest complete run (Δp0 = {dp_mm:g} mm{alpha_txt}, run {ref_id}); no "
                               "measurement in the run files")
        acc.reference_kind[case] = "finest run"
    acc.reference_run[case] = ref_id
    vs = f"computed vs the {alpha_txt} run" if one_spacing else "computed vs the finest complete run"
    ref = bend_profile(study.datasets[ref_id], "inner")
    for rid in group.index:
        if np.isfinite(acc.cv[rid]) or acc.reason[rid]:
            continue
        ds = study.datasets.get(rid)
        if ds is None:
            acc.reason[rid] = "run not complete"
            continue
        value, why = cv_rmse_against(*bend_profile(ds, "inner"), *ref)
        acc.cv[rid], acc.reason[rid] = value, why
        if np.isfinite(value):
            acc.source[rid] = "reference run (0 by construction)" if rid == ref_id else vs


__all__ = ["cv_rmse", "cv_rmse_against", "Accuracy", "finest_run", "study_accuracy"]
