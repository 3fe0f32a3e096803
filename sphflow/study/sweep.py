"""A sweep: run what a study still lacks, drive its onset searches, and write study.nc.

The sweep is the one place that joins the pieces: the study's runs (sphflow.study.spec), the
files already on disk (resume), an executor (serial or dask), the onset searches (onset) and
the aggregation (sphflow.io.studyfile). It holds no state of its own beyond one call: what is
done is what is complete in ``results/<study>/runs/``, so stopping a sweep at any moment and
running it again finishes the rest.

Order of events: every selected run is decided from disk (skip, reuse or run) and the runs
are submitted together; the onset searches ask for their first brackets at once and for each
next probe as soon as the one before it is back, so several h0/D searches share the workers.
When everything is back, the complete runs of the study (all of them, not only the selected
ones) are aggregated into ``study.nc`` and the searches written to ``onset.nc``.
"""

from __future__ import annotations

import fnmatch
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from ..config import ConfigError, to_dict
from ..diagnostics.classify import UNSTABLE
from ..io.runfile import read_gauge_met, run_file_status
from ..io.studyfile import aggregate_runs, varying_parameters, write_study_file
from .executors import RunOutcome, RunTask, SerialExecutor, accepts_keyword, default_run_function
from .onset import OnsetResult, OnsetSearch, searches_for
from .onsetfile import onset_dataset, write_onset_file
from .progress import Progress
from .resume import ELSEWHERE, Decision, StudyFolders, decide, other_studies, reuse
from .spec import RunSpec, Study, select_runs


@dataclass
class SweepResult:
    """What a sweep did: a decision and (if it ran) an outcome per run, and the searches."""

    study: Study
    folders: StudyFolders
    decisions: dict[str, tuple[RunSpec, Decision]] = field(default_factory=dict)
    outcomes: dict[str, RunOutcome] = field(default_factory=dict)
    onset: list[OnsetResult] = field(default_factory=list)
    study_file: Path | None = None
    onset_file: Path | None = None
    interrupted: bool = False

    @property
    def failed(self) -> list[RunOutcome]:
        return [o for o in self.outcomes.values() if o.state == "failed"]

    @property
    def elsewhere(self) -> list[RunOutcome]:
        """Runs another process is computing (it holds their locks): not done here."""
        return [o for o in self.outcomes.values() if o.state == ELSEWHERE]

    @property
    def exit_code(self) -> int:
        """130 after an interrupt, 1 if a run failed for infrastructure reasons, 4 if runs were
        left to another process computing them, else 0."""
        if self.interrupted:
            return 130
        if self.failed:
            return 1
        return 4 if self.elsewhere else 0


def sweep(study: Study, out: str | Path = "results", *, executor=None, run_function: Callable | None = None,
          match: list[str] | None = None, force: bool = False, retry_failed: bool = False,
          dry_run: bool = False, progress: Progress | None = None) -> SweepResult:
    """Run the study's missing runs and searches; see the module docstring.

    ``executor`` defaults to a :class:`SerialExecutor` with ``run_function`` (which itself
    defaults to sphflow.run.run_one); a given executor is used but not closed. With
    ``dry_run`` nothing is computed or written: the decisions are made and returned.
    """
    out = Path(out)
    folders = StudyFolders(out / study.name)
    progress = progress or Progress(study.name)
    own = executor is None and not dry_run
    if own:
        executor = SerialExecutor(run_function, retries=study.retries)
    driver = _Driver(study, folders, executor, progress, force=force, retry_failed=retry_failed,
                     submit=not dry_run, elsewhere=other_studies(out, folders))
    try:
        driver.run(select_runs(study.runs, match), _selected_searches(study, match))
    except KeyboardInterrupt:
        driver.result.interrupted = True
        if executor is not None:
            executor.abandon()
        progress.close()
        progress.note(f"{study.name}: interrupted; complete runs are kept, rerun the same command to finish the rest")
        return driver.result
    finally:
        if own:
            executor.close()
    progress.close()
    if not dry_run:
        driver.write_files()
    return driver.result


def _selected_searches(study: Study, match: list[str] | None) -> set[float]:
    """h0/D values whose search the patterns select (matched against "ONSETNAME/h0_over_D=...")."""
    if study.onset is None:
        return set()
    if not match:
        return set(study.onset.h0_over_D)
    return {eta for eta in study.onset.h0_over_D
            if any(fnmatch.fnmatchcase(f"{study.onset.name}/h0_over_D={eta:g}", p) for p in match)}


class _Driver:
    """The event loop of one sweep (one instance per call of :func:`sweep`)."""

    def __init__(self, study: Study, folders: StudyFolders, executor, progress: Progress, *, force: bool,
                 retry_failed: bool, submit: bool, elsewhere: list[Path]):
        self.study, self.folders, self.executor, self.progress = study, folders, executor, progress
        self.force, self.retry_failed, self.submit, self.elsewhere = force, retry_failed, submit, elsewhere
        self.result = SweepResult(study, folders)
        self.labels: dict[str, str] = {}
        self.specs: dict[str, RunSpec] = {}
        self.waiting: dict[str, list[tuple[OnsetSearch, float]]] = {}
        self.ready: list[tuple[OnsetSearch, float, RunOutcome]] = []
        self.searches: list[tuple[OnsetSearch, float]] = []
        self.replay_only: set[int] = set()
        """Searches not selected by --match: they report what is on disk but submit nothing."""
        self._unsafe_ok: str | None = None

    # ------------------------------------------------------------------ the loop

    def run(self, runs: list[RunSpec], search_etas: set[float]) -> None:
        for spec in runs:
            self.request(spec)
        if self.study.onset is not None:
            for search, screening in searches_for(self.study.onset, self.study.base.scene):
                if search.h0_over_D not in search_etas:
                    self.replay_only.add(id(search))
                self.searches.append((search, screening))
        self.feed_searches()
        self.show()
        while self.submit and self.executor.in_flight():
            self.show()
            for task, outcome in self.executor.next_done(timeout=1.0):
                self.finish(task, outcome)
            self.feed_searches()
        self.feed_searches()
        for search, _ in self.searches:
            if not search.done:
                search.abort("the search ended with no probe pending and no result (see the failed runs above)")
        self.result.onset = [search.result(screening) for search, screening in self.searches]
        self.progress.searches = 0
        self.show()

    def request(self, spec: RunSpec, search: OnsetSearch | None = None, froude: float = math.nan,
                may_submit: bool = True) -> None:
        """Make sure run ``spec`` gets done; tell ``search`` its class when it is."""
        rid = spec.run_id
        self.labels.setdefault(rid, spec.label)
        if search is not None:
            self.waiting.setdefault(rid, []).append((search, froude))
        if rid in self.result.outcomes:
            self._deliver(rid)
            return
        if rid in self.specs:
            return  # already submitted; the outcome will be delivered to every waiter
        self.specs[rid] = spec
        decision = decide(self.folders, rid, force=self.force, retry_failed=self.retry_failed,
                          elsewhere=self.elsewhere)
        self.result.decisions[rid] = (spec, decision)
        if decision.action in ("skip", "reuse"):
            if decision.action == "reuse" and self.submit:
                reuse(decision, self.folders, rid)
            self.progress.skip()
            self.result.outcomes[rid] = RunOutcome(rid, spec.label, "skipped", decision.flow_class,
                                                   message=decision.reason)
            self._deliver(rid)
        elif decision.action == ELSEWHERE:
            self.progress.add()
            self.finish(None, RunOutcome(rid, spec.label, ELSEWHERE, message=decision.reason))
        elif not (self.submit and may_submit):
            self.result.outcomes[rid] = RunOutcome(rid, spec.label, "not_run", message=decision.reason)
            self._deliver(rid)
        elif spec.allow_unsafe and self._unsafe_refusal():
            self.progress.add()
            self.finish(None, RunOutcome(rid, spec.label, "failed", message=(
                f"allow_unsafe {list(spec.allow_unsafe)} needs a run function that accepts allow_unsafe=; "
                f"{self._unsafe_refusal()}")))
        else:
            self.folders.create()
            self.progress.add()
            self.executor.submit(RunTask(rid, spec.label, spec.config, str(self.folders.run_path(rid)),
                                         str(self.folders.log_path(rid)), spec.allow_unsafe,
                                         overwrite=decision.overwrite))

    def finish(self, task: RunTask | None, outcome: RunOutcome) -> None:
        self.result.outcomes[outcome.run_id] = outcome
        self.progress.finished(outcome.state, outcome.flow_class)
        if outcome.state == "failed":
            log = self.folders.log_path(outcome.run_id)
            self.progress.note(f"{self.study.name}: run {outcome.label} ({outcome.run_id}) failed: {outcome.message}"
                               f" (log: {log})")
        elif outcome.state == ELSEWHERE and self.submit:
            self.progress.note(f"{self.study.name}: run {outcome.label} ({outcome.run_id}) skipped, in progress "
                               f"elsewhere: {outcome.message.removeprefix('in progress elsewhere: ')}")
        self._deliver(outcome.run_id)

    def _deliver(self, rid: str) -> None:
        outcome = self.result.outcomes[rid]
        for search, froude in self.waiting.pop(rid, []):
            self.ready.append((search, froude, outcome))

    def feed_searches(self) -> None:
        """Give the searches their results and submit whatever they ask for next."""
        changed = True
        while changed:
            changed = False
            while self.ready:
                search, froude, outcome = self.ready.pop(0)
                changed = True
                if outcome.state == "not_run":
                    search.abort("not run in this sweep (dry run or not selected by --match); probes so far are kept")
                elif outcome.state == ELSEWHERE:
                    search.abort(f"the probe at Fr0 = {froude:.4g} is in progress elsewhere ({outcome.message}); "
                                 "rerun the sweep once it is done")
                elif outcome.state == "failed" or outcome.flow_class is None:
                    search.abort(f"the probe at Fr0 = {froude:.4g} failed to run: {outcome.message}")
                else:
                    search.tell(froude, outcome.flow_class, read_gauge_met(self.folders.run_path(outcome.run_id)))
            for search, _ in self.searches:
                for froude in search.wanted():
                    changed = True
                    self._probe(search, froude)
        self.progress.searches = sum(not s.done for s, _ in self.searches)

    def _probe(self, search: OnsetSearch, froude: float) -> None:
        try:
            spec = self.study.onset_probe(search.h0_over_D, froude)
        except ConfigError as err:
            search.abort(f"the probe at Fr0 = {froude:.4g} is not a valid run: {err}")
            return
        self.request(spec, search, froude, may_submit=id(search) not in self.replay_only)

    def show(self) -> None:
        self.progress.running = min(self.executor.in_flight(), self.executor.slots) if self.submit else 0
        self.progress.show()

    # ------------------------------------------------------------------ hooks

    def _unsafe_refusal(self) -> str:
        """Why unsafe runs cannot be passed to the run function ("" when they can)."""
        if self._unsafe_ok is None:
            function = getattr(self.executor, "run_function", None)
            if function is None:
                try:
                    function = default_run_function()
                except ImportError as err:
                    self._unsafe_ok = f"sphflow.run.run_one cannot be imported ({err})"
                    return self._unsafe_ok
            name = getattr(function, "__qualname__", repr(function))
            self._unsafe_ok = "" if accepts_keyword(function, "allow_unsafe") else f"{name} does not"
        return self._unsafe_ok

    # ------------------------------------------------------------------ files

    def write_files(self) -> None:
        """study.nc from every complete run of the study, onset.nc from the searches."""
        complete = {}
        specs = {spec.run_id: spec for spec in self.study.runs}
        specs.update(self.specs)
        for rid, spec in specs.items():
            path = self.folders.run_path(rid)
            if run_file_status(path)[0] == "complete":
                complete[rid] = spec
        if complete:
            axes = study_axes(self.study, [spec.config for spec in complete.values()])
            labels = {rid: self.labels.get(rid, spec.label) for rid, spec in complete.items()}
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # files were checked just above
                ds = aggregate_runs([self.folders.run_path(rid) for rid in complete], study_name=self.study.name,
                                    axes=axes, case_labels=labels, study_runs=specs,
                                    base_parameters=to_dict(self.study.base, include_output=False))
            self.result.study_file = write_study_file(ds, self.folders.study_file)
        if self.result.onset:
            ids = {}
            for rid, spec in self.specs.items():
                key = (spec.params.get("scene.h0_over_D"), spec.params.get("scene.froude"))
                if rid in self.result.outcomes and None not in key:
                    ids[(float(key[0]), round(float(key[1]), 6))] = rid
            ds = onset_dataset(self.result.onset, self.study.onset, self.study.name, ids)
            self.result.onset_file = write_onset_file(ds, self.folders.onset_file)


def study_axes(study: Study, configs) -> list[str]:
    """The study's declared axes, then any other parameter that differs between its runs
    (sphflow.io.studyfile.varying_parameters)."""
    return varying_parameters([to_dict(c, include_output=False) for c in configs], study.axes)


def summary_lines(result: SweepResult) -> list[str]:
    """What a person wants to read when a sweep ends."""
    counts: dict[str, int] = {}
    for spec, decision in result.decisions.values():
        counts[decision.action] = counts.get(decision.action, 0) + 1
    states: dict[str, int] = {}
    for outcome in result.outcomes.values():
        states[outcome.state] = states.get(outcome.state, 0) + 1
    lines = [f"{result.study.name}: {len(result.decisions)} run(s): {states.get('complete', 0)} computed, "
             f"{states.get('skipped', 0)} already complete or reused, "
             + (f"{states[ELSEWHERE]} in progress elsewhere (not done here), " if states.get(ELSEWHERE) else "")
             + f"{states.get('failed', 0)} failed"
             + (f", {states['not_run']} not run" if states.get("not_run") else "")]
    for o in result.elsewhere:
        who = o.message.removeprefix("in progress elsewhere: ")
        lines.append(f"  in progress elsewhere: {o.label} ({o.run_id}): {who}")
    if result.elsewhere:
        lines.append("  rerun the same command once they are done, to aggregate them into study.nc")
    unstable = [o for o in result.outcomes.values() if o.flow_class == UNSTABLE]
    if unstable:
        lines.append(f"  {len(unstable)} run(s) unstable (flow class {UNSTABLE}): "
                     + ", ".join(o.label for o in unstable) + "; --retry-failed re-runs them")
    for r in result.onset:
        onset = (f"Fr0 onset = {r.froude_onset:.4g} (bracket {r.froude_lo:.4g} .. {r.froude_hi:.4g})"
                 if math.isfinite(r.froude_onset) else "no bracket")
        lines.append(f"  onset h0/D = {r.h0_over_D:g}: {onset}; {r.status}: {r.reason}; {len(r.probes)} probe(s); "
                     f"first bracket from {r.first_guess_note}")
    if result.study_file:
        lines.append(f"  study file: {result.study_file}")
    if result.onset_file:
        lines.append(f"  onset file: {result.onset_file}")
    return lines


def plan_lines(result: SweepResult, costs: dict | None = None, notes: dict | None = None) -> list[str]:
    """The dry-run table: one line per run with its label, run_id, action and reason, the
    estimated particles, steps and memory of the runs in ``costs`` (run_id -> cost.RunCost),
    and a note for the runs in ``notes`` (run_id -> text)."""
    from ..memory import format_bytes
    from .cost import format_count

    lines = []
    for rid, (spec, decision) in result.decisions.items():
        cost = (costs or {}).get(rid)
        extra = f"  {format_count(cost.particles)} particles, ~{format_count(cost.steps)} steps" if cost else ""
        if cost is not None and math.isfinite(cost.memory_bytes):
            extra += f", ~{format_bytes(cost.memory_bytes)}"
        if rid in (notes or {}):
            extra += f"  {notes[rid]}"
        lines.append(f"{decision.action:6s} {rid}  {spec.label}  ({decision.reason}){extra}")
    for r in result.onset:
        lines.append(f"onset  h0/D = {r.h0_over_D:g}: first bracket from {r.first_guess_note}; "
                     f"{len(r.probes)} probe(s) complete on disk")
    return lines


__all__ = ["SweepResult", "sweep", "study_axes", "summary_lines", "plan_lines"]
