"""Adaptive search for the onset of helical flow: bracket and bisect Fr0 at one h0/D.

Mapping the onset with a fixed grid spends most runs far from the boundary, where the class
is obvious. This search places runs where they decide something: it starts from a bracket
around the analytic screening estimate (:func:`sphflow.hydraulics.screening_onset_froude`,
Knapp-Ippen theory transplanted onto the circular section: an APPROXIMATION used only to place
the first two runs), widens the bracket while both ends give the same class, and then
bisects between the highest no_turning and the lowest helical Fr0 until the bracket is
narrower than the tolerance.

A choking or unstable result ends the search at that h0/D with a reason: choking means the
onset of helical flow lies below a different mechanism, and an unstable run says nothing
about the physics. A helical run at a lower Fr0 than a no_turning run ends it too (the class
is not monotone there, so bisection would be meaningless).

The search is ask/tell and knows nothing about executors: :meth:`OnsetSearch.wanted` gives
the Fr0 values to run now (two at first, so both ends of the first bracket run in parallel),
:meth:`OnsetSearch.tell` records a class. Given the same results it asks for the same Fr0
values, so every probe is an ordinary content-addressed run and a rerun resumes for free.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..diagnostics.classify import HELICAL, INCONCLUSIVE, NO_TURNING, class_name
from ..hydraulics import screening_onset_froude

#: Probe values are rounded so that they (and their run_ids) are stable across reruns.
DIGITS = 4


@dataclass(frozen=True)
class OnsetSettings:
    """How the adaptive onset search brackets and bisects Fr0 (see sphflow.study.onset)."""

    name: str = "onset"
    h0_over_D: tuple[float, ...] = ()
    tolerance: float = 0.05
    max_runs: int = 10
    bracket_half_width: float = 0.4
    widen_factor: float = 2.0
    froude_min: float = 1.1
    froude_max: float = 4.0


def screening_guess(scene, h0_over_D: float, settings: OnsetSettings) -> tuple[float, float, str]:
    """First guess of the onset Fr0, the screening estimate (NaN if none) and where the guess came from.

    Uses the analytic screening estimate (an approximation, see sphflow.hydraulics); when it
    has no answer (very full pipes, or no crossing below 20) the middle of the allowed range.
    """
    try:
        guess = screening_onset_froude(scene.diameter, h0_over_D, scene.bend_radius,
                                       math.radians(scene.deflection_deg))
    except ValueError as err:
        guess, why = math.nan, str(err)
    else:
        why = "no crossing"
    if math.isfinite(guess):
        return guess, guess, f"screening estimate (Knapp-Ippen, approximate): Fr0 = {guess:.4g}"
    middle = 0.5 * (settings.froude_min + settings.froude_max)
    return middle, math.nan, f"screening estimate unavailable ({why}); started from the middle of the range, Fr0 = {middle:.4g}"


@dataclass
class OnsetResult:
    """What one h0/D's search found, with every probe it made."""

    h0_over_D: float
    status: str
    """"converged" (bracket narrower than the tolerance), "open" (a probe could not establish its
    class, or missed the gauge depth, so the bracket could not be narrowed further: the bracket
    holds only probes that did), "stopped" (with a reason) or "running"."""
    reason: str
    froude_lo: float
    """Highest Fr0 seen with no_turning below the bracket (NaN if none)."""
    froude_hi: float
    """Lowest Fr0 seen with helical flow (NaN if none)."""
    screening_froude: float
    first_guess_note: str
    probes: list[tuple[float, int]] = field(default_factory=list)

    @property
    def froude_onset(self) -> float:
        """Middle of the final bracket; NaN unless a no_turning / helical bracket was found."""
        if math.isfinite(self.froude_lo) and math.isfinite(self.froude_hi):
            return 0.5 * (self.froude_lo + self.froude_hi)
        return math.nan


class OnsetSearch:
    """Bracket-and-bisect search of the helical onset Fr0 at one h0/D (ask/tell)."""

    def __init__(self, h0_over_D: float, first_guess: float, settings: OnsetSettings, note: str = ""):
        self.h0_over_D = h0_over_D
        self.settings = settings
        self.first_guess = first_guess
        self.note = note
        half = settings.bracket_half_width
        self.lo = self._clamp(first_guess - half)
        self.hi = self._clamp(first_guess + half)
        if self.hi - self.lo < settings.tolerance:  # the guess sits on a limit: open the bracket inwards
            self.lo, self.hi = self._clamp(self.hi - 2 * half), self._clamp(self.lo + 2 * half)
        self.phase = "bracket"
        self.status = "running"
        self.reason = ""
        self.known: dict[float, int] = {}
        self.unusable: dict[float, str] = {}
        """Probes that may not bound the bracket (Fr0 -> why): inconclusive, or off the gauge depth."""
        self.asked: set[float] = set()

    # ------------------------------------------------------------------ ask / tell

    @property
    def done(self) -> bool:
        return self.status != "running"

    def wanted(self) -> list[float]:
        """Fr0 values to run now that have not been asked for yet ([] while waiting or done)."""
        if self.done:
            return []
        if self.phase == "bracket":
            targets = [self.lo, self.hi]
        else:
            middle = self._round(0.5 * (self.lo + self.hi))
            if middle in (self.lo, self.hi):  # the bracket is as narrow as probe values can be
                self.status = "converged"
                self.reason = f"bracket [{self.lo:.6g}, {self.hi:.6g}] is at the resolution of probe values"
                return []
            targets = [middle]
        new = [x for x in targets if x not in self.known and x not in self.asked]
        room = self.settings.max_runs - len(self.known | dict.fromkeys(self.asked))
        new = new[:max(room, 0)]
        self.asked.update(new)
        return new

    def tell(self, froude: float, flow_class: int, gauge_met: bool = True) -> None:
        """Record the class of a probe and move the search on.

        A probe that could not establish its class (inconclusive), or whose achieved gauge
        depth missed h0 by more than the gauge tolerance (``gauge_met`` False: its class
        belongs to another h0/D), never bounds the bracket: the search ends there with status
        "open" and the bracket of the probes that did.
        """
        froude = self._round(froude)
        self.asked.discard(froude)
        self.known[froude] = int(flow_class)
        if self.done:
            return
        why = ""
        if flow_class == INCONCLUSIVE:
            why = "could not establish its class (never steady; see its run file)"
        elif flow_class in (NO_TURNING, HELICAL) and not gauge_met:
            why = f"gave {class_name(flow_class)} but missed the gauge depth h0 by more than the gauge tolerance"
        if why:
            self.unusable[froude] = why
            lo, hi = self._bracket_from_known()
            self.status = "open"
            self.reason = (f"the probe at Fr0 = {froude:.4g} {why}; the bracket stays open at "
                           f"[{lo:.4g}, {hi:.4g}] (NaN: no bound) from the probes that established their class")
            return
        if flow_class not in (NO_TURNING, HELICAL):
            self._stop(f"Fr0 = {froude:.4g} gave {class_name(flow_class)}; the search at this h0/D ends there")
        elif self.phase == "bracket":
            self._bracket_step()
        else:
            if froude == self._round(0.5 * (self.lo + self.hi)):
                if flow_class == NO_TURNING:
                    self.lo = froude
                else:
                    self.hi = froude
        if not self.done and self.phase == "bisect" and self.hi - self.lo <= self.settings.tolerance:
            self.status = "converged"
            self.reason = f"bracket [{self.lo:.4g}, {self.hi:.4g}] is within the tolerance {self.settings.tolerance:g}"
        if not self.done and len(self.known) >= self.settings.max_runs and not self.asked:
            self._stop(f"max_runs = {self.settings.max_runs} reached before the bracket was within the tolerance")

    def abort(self, reason: str) -> None:
        """End the search from outside (a probe could not be run at all)."""
        self.asked.clear()
        self._stop(reason)

    def result(self, screening_froude: float = math.nan) -> OnsetResult:
        lo, hi = self._bracket_from_known()
        return OnsetResult(self.h0_over_D, self.status, self.reason, lo, hi, screening_froude, self.note,
                           sorted(self.known.items()))

    # ------------------------------------------------------------------ internals

    def _bracket_step(self) -> None:
        if self.lo not in self.known or self.hi not in self.known:
            return  # wait for the other end
        s = self.settings
        low, high = self.known[self.lo], self.known[self.hi]
        width = self.hi - self.lo
        if (low, high) == (NO_TURNING, HELICAL):
            self.phase = "bisect"
        elif (low, high) == (NO_TURNING, NO_TURNING):
            if self.hi >= s.froude_max:
                self._stop(f"no helical flow up to froude_max = {s.froude_max:g}")
            else:
                self.lo, self.hi = self.hi, self._clamp(self.hi + s.widen_factor * width)
        elif (low, high) == (HELICAL, HELICAL):
            if self.lo <= s.froude_min:
                self._stop(f"helical flow already at froude_min = {s.froude_min:g}")
            else:
                self.lo, self.hi = self._clamp(self.lo - s.widen_factor * width), self.lo
        else:
            self._stop(f"helical at Fr0 = {self.lo:.4g} but no_turning at Fr0 = {self.hi:.4g}: "
                       f"the class is not monotone in Fr0 here")

    def _bracket_from_known(self) -> tuple[float, float]:
        """Highest no_turning below the lowest helical Fr0 among the probes."""
        usable = {f: c for f, c in self.known.items() if f not in self.unusable}
        helical = [f for f, c in usable.items() if c == HELICAL]
        hi = min(helical) if helical else math.nan
        calm = [f for f, c in usable.items() if c == NO_TURNING and not f > hi]
        lo = max(calm) if calm else math.nan
        return lo, hi

    def _stop(self, reason: str) -> None:
        self.status = "stopped"
        self.reason = reason

    def _clamp(self, x: float) -> float:
        return self._round(min(max(x, self.settings.froude_min), self.settings.froude_max))

    @staticmethod
    def _round(x: float) -> float:
        return round(float(x), DIGITS)


def searches_for(settings: OnsetSettings, scene) -> list[tuple[OnsetSearch, float]]:
    """One search per h0/D, each with the screening estimate it started from (NaN if none)."""
    out = []
    for eta in settings.h0_over_D:
        guess, screening, note = screening_guess(scene, eta, settings)
        out.append((OnsetSearch(eta, guess, settings, note), screening))
    return out


__all__ = ["OnsetSettings", "screening_guess",
           "OnsetResult", "OnsetSearch", "searches_for"]
