"""Cache of matched buffer columns: one small JSON file per inflow (issue 3, item 6).

A run whose gauge-depth match succeeded (sphflow.scenes.gauge_matching) stores the column it
ended with; a later run with the same inflow starts from it, so its spin-up needs no
corrections. The key is what decides the flow at the gauge: the fluid and numerics sections in
full, and of the scene the pipe diameter, h0/D, Fr0, the buffer offset, the prefill, the
invert slope, the inflow mode, the match tolerance and the distance from the inflow section
to the gauge. The bend, the downstream reach and the probes are left out: supercritical flow
carries no information upstream (docs/method.md, the scene-length measurement). Files are written
atomically, so concurrent study workers at worst both write the same entry.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from ..config import RunConfig, identity_dict
from .runfile import atomic_write

SCENE_KEYS = ("diameter", "h0_over_D", "froude", "buffer_offset_dp", "prefill", "bottom_slope", "inflow_mode",
              "gauge_tolerance")


#: How the gauge reads the depth; part of the key, so that columns matched to an earlier
#: reading are not reused. "colour-support": the colour function over every particle within 2h
#: of the probe line (2026-12-17; before, only the 2 dp section band, which read 0.3 dp low).
GAUGE_READING = "colour-support"

#: How a column lays out its partial top row; part of the key for the same reason.
#: "spread-row": spread evenly over the row (2026-12-17; before, its most central points).
COLUMN_LAYOUT = "spread-row"


def inflow_key(config: RunConfig) -> str:
    """The cache key of a conduit run's inflow (sha256 of its canonical JSON, 16 hex digits).

    Numerics options at their default that the run_id leaves out (sphflow.config.identity_dict)
    are left out here too, so a cache written before such an option existed still matches.
    """
    scene = config.scene
    params = identity_dict(config)
    gauge = next(sec for sec in scene.sections(config) if sec.kind == "gauge")
    inflow = {k: params["scene"].get(k, 0.0) for k in SCENE_KEYS}
    inflow["inflow_to_gauge_m"] = round(gauge.s - scene.centreline.s_inflow, 9)
    keyed = {"schema_version": params["schema_version"], "fluid": params["fluid"],
             "numerics": params["numerics"], "inflow": inflow, "gauge_reading": GAUGE_READING,
             "column_layout": COLUMN_LAYOUT}
    text = json.dumps(keyed, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


class GaugeCache:
    """Matched columns under ``folder``, one ``<key>.json`` each."""

    def __init__(self, folder):
        self.folder = Path(folder)

    def path(self, key: str) -> Path:
        return self.folder / f"{key}.json"

    def lookup(self, key: str) -> dict | None:
        """The stored entry, or None if there is none or it does not read as one."""
        try:
            entry = json.loads(self.path(key).read_text())
        except (OSError, ValueError):
            return None
        particles = entry.get("particles_per_slice") if isinstance(entry, dict) else None
        if isinstance(particles, bool) or not isinstance(particles, int) or particles < 1:
            return None
        return entry

    def store(self, key: str, entry: dict) -> Path:
        text = json.dumps(entry, indent=1, sort_keys=True, default=float)
        return atomic_write(self.path(key), lambda tmp: tmp.write_text(text))
