"""Particle snapshots of a run as a VTK series (``output.vtk_snapshots``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..config import RunConfig


class SnapshotWriter:
    """Writes a particle snapshot each ``output.vtk_interval`` of simulated time (a class, not
    a closure, so that a checkpoint can carry it and a resumed run continues its series)."""

    def __init__(self, config: RunConfig, run_path: Path):
        from ..io.vtk import SnapshotSeries

        self.series = SnapshotSeries(run_path.parent / f"{run_path.stem}_vtk", "particles")
        self.interval = config.output.vtk_interval
        self.next_time = 0.0

    def __call__(self, s) -> None:
        if s.time + 1e-12 < self.next_time:
            return
        st = s.state
        n = st.n_active
        points = np.stack([st.x[:n], st.y[:n], st.z[:n]], axis=1)
        self.series.add(s.time, points, {"velocity": np.stack([st.vx[:n], st.vy[:n], st.vz[:n]], axis=1),
                                         "density": st.rho[:n], "kind": st.kind[:n].astype(np.int32)})
        self.next_time += self.interval
