"""The start filled to the outflow (scene.prefill_extent = 'conduit', sphflow.scenes.conduit).

What it must be: the uniform-flow state of the upstream prefill carried along the axis, so
- each piece of the conduit (upstream reach, bend, downstream reach) carries the prescribed
  discharge Q (mass conservation of the start; tolerance 1%: in the bend each line of
  particles at offset eta has round((R - eta) Theta / dp) stations, and the rounding moves a
  line's flux by up to half a particle in about 28 at 12.5 mm, averaging out over the 54
  lines of the section);
- every particle moves along the local axis at the one lattice speed (to round-off);
- the default ('upstream') builds exactly the start of before, and its run_id is unchanged
  (the field is omitted from the identity at its default, so kept runs are still reused);
- a run filled to the outflow may stop once the inflow's state has reached the farthest probed
  section and two steady windows have followed, the others after 1.5 domain transits.
"""

from __future__ import annotations

import numpy as np
import pytest

from sphflow.api import build_simulation
from sphflow.config import ConfigError, identity_dict, run_id
from sphflow.scenefile import load_scene_file
from sphflow.scenes.conduit import run_time_needed
from sphflow.scenes.estimate import particle_count
from sphflow.scenes.pipe_geometry import sweep_section, water_column
from sphflow.scenes.steady_watch import TRANSITS_BEFORE_STEADY
from sphflow.sph.eos import hydrostatic_density
from sphflow.sph.state import FLUID

SCENE = "studies/scenes/calibration_helical.toml"
DP = 0.0125


def built(extent: str | None, dp: float = DP, **overrides):
    values = {"numerics.dp": dp, **overrides}
    if extent is not None:
        values["scene.prefill_extent"] = extent
    config = load_scene_file(SCENE, values)
    sim, setup = build_simulation(config)
    return config, sim.state, setup.facts


def fluid_arrays(state):
    n = state.n_active
    keep = state.kind[:n] == FLUID
    return {name: getattr(state, name)[:n][keep] for name in ("x", "y", "z", "vx", "vy", "vz", "rho")}


def test_the_default_is_the_upstream_prefill_and_keeps_the_run_id():
    config_default, state_default, facts_default = built(None)
    config_upstream, state_upstream, _ = built("upstream")
    assert config_default.scene.prefill_extent == "upstream"
    assert "prefill_extent" not in identity_dict(config_default)["scene"]
    assert run_id(config_default) == run_id(config_upstream)
    a, b = fluid_arrays(state_default), fluid_arrays(state_upstream)
    for name in a:
        np.testing.assert_array_equal(a[name], b[name])
    s, _, _ = config_default.scene.centreline.locate(a["x"], a["y"], a["z"])
    assert s.max() < 0.0  # upstream only
    assert np.all(a["vy"] == 0.0)
    # the start of before 3f12de6, written out: the section lattice swept from the inflow to the
    # bend start, all at Q / (n dp^2) along x, hydrostatic below h0
    scene, line = config_default.scene, config_default.scene.centreline
    h0 = scene.h0_over_D * scene.diameter
    section = water_column(scene.diameter, DP, h0 + 1e-9 * DP, DP)
    points = sweep_section(line, section, line.s_inflow, 0.0, DP)
    discharge = facts_default.discharge
    np.testing.assert_array_equal(np.sort(a["x"]), np.sort(points[:, 0]))
    assert len(a["x"]) == len(points)
    np.testing.assert_array_equal(a["vx"], discharge / (len(section) * DP * DP))
    _, _, zeta = line.locate(a["x"], a["y"], a["z"])
    f = config_default.fluid
    np.testing.assert_array_equal(a["rho"], hydrostatic_density(h0 - zeta, f.rho0, f.tait_b, f.gamma, f.gravity))
    assert run_id(load_scene_file(SCENE, {"numerics.dp": DP, "scene.prefill_extent": "conduit"})) != run_id(config_default)


def test_the_conduit_start_carries_q_through_every_slice_along_the_axis():
    config, state, facts = built("conduit")
    line, f = facts.centreline, fluid_arrays(state)
    s, eta, _ = line.locate(f["x"], f["y"], f["z"])
    assert s.min() > line.s_inflow and s.max() < line.s_outflow
    assert s.max() > line.s_outflow - DP  # filled to the outflow
    _, _, tx, ty, nx, ny = line.frame(s)
    speed = np.sqrt(f["vx"] ** 2 + f["vy"] ** 2 + f["vz"] ** 2)
    np.testing.assert_allclose(speed, speed[0], rtol=1e-12)
    np.testing.assert_allclose(f["vx"] * nx + f["vy"] * ny, 0.0, atol=1e-12 * speed[0])
    assert np.all(f["vx"] * tx + f["vy"] * ty > 0.0)
    # discharge over each piece of the conduit, a band of centreline length L: each particle
    # carries its volume dp^3 at its speed along the axis, its share of the section being
    # R / (R - eta) in the bend (Centreline.area_weight). Whole pieces, since the lines of the
    # bend have stations of their own spacing: a band a few dp long aliases with them (+-15%
    # over 1.6 dp at 12.5 mm, measured).
    for start, end in ((line.s_inflow, 0.0), (0.0, line.arc_length), (line.arc_length, line.s_outflow)):
        inside = (s > start) & (s < end)
        along = f["vx"][inside] * tx[inside] + f["vy"][inside] * ty[inside]
        weight = line.area_weight(s[inside], eta[inside])
        discharge = float(np.sum(along * weight) * DP**3 / (end - start))
        assert discharge == pytest.approx(facts.discharge, rel=0.01), (start, end)


def test_the_estimate_still_counts_the_built_slots():
    """The recycled pool takes up what the prefill does not use, so the slots are the same;
    the estimate must not count the prefilled water twice."""
    for extent in ("upstream", "conduit"):
        config, state, _ = built(extent, 0.015)
        assert particle_count(config).slots == pytest.approx(state.n_total, rel=1e-9), extent


def test_a_conduit_start_may_stop_once_flushed_past_the_last_probed_section_and_two_windows():
    config, _, facts = built("conduit")
    watch, t = facts.watch, config.time
    assert watch.filled_to_outflow
    last = max(sec.s for sec in facts.sections)
    assert last > watch.last_watched_s  # the downstream sections, whose heads give xi
    flush = (last - facts.centreline.s_inflow) / facts.mean_velocity
    assert watch.earliest_stop(0.0) == pytest.approx(flush + 2.0 * t.steady_window, rel=1e-12)
    needed, why = run_time_needed(config.scene, config)
    assert needed == pytest.approx(flush + 2.0 * t.steady_window, rel=1e-12)
    assert "last probed section" in why
    config_up, _, facts_up = built("upstream")
    assert facts_up.watch.earliest_stop(0.0) == pytest.approx(TRANSITS_BEFORE_STEADY * facts_up.watch.transit_time,
                                                               rel=1e-12)


@pytest.mark.parametrize("values, names", [
    ({"scene.prefill_extent": "bend"}, ("scene.prefill_extent", "'bend'", "'upstream' or 'conduit'")),
    ({"scene.prefill_extent": "conduit", "scene.prefill": False}, ("scene.prefill_extent", "scene.prefill = False")),
])
def test_bad_extents_are_refused_by_name(values, names):
    with pytest.raises(ConfigError) as err:
        load_scene_file(SCENE, {"numerics.dp": DP, **values})
    for name in names:
        assert name in str(err.value)
