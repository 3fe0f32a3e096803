"""Open-channel hydraulics of part-full circular pipes, and an analytic
screening estimate of helical-flow onset in pipe bends.

Everything is in SI units (m, s, m^3/s, m/s^2).  Angles are radians inside
the functions; argument and return names carry ``_rad`` (or ``_deg``) where
an angle crosses the API.

Contents
--------
One module each; everything public is importable from ``sphflow.hydraulics``.

* ``section``: circular-segment geometry for flow depth ``h`` in a pipe of diameter ``D``
  (``0 < h <= D``): wetted central angle, flow area, top width, wetted
  perimeter, hydraulic radius, hydraulic depth.
* ``uniform_flow``: the pipe Froude number ``Fr0 = Q / sqrt(g D h0^4)`` used by the reference
  paper (``measured_froude_number`` for a run's measured means, NaN-tolerant), its inverse,
  the mean velocity and the classical Froude number
  ``V0 / sqrt(g A / b)``; ``uniform_inflow_state`` bundles them.
* ``screening``: an APPROXIMATE, analytic screening estimate of whether the
  supercritical shock wave at the outer wall of a bend climbs to the pipe
  crown (the precursor of helical / "rolling" flow).  It transplants the
  Knapp-Ippen standing-wave theory for RECTANGULAR channels (Chow 1959,
  ch. 17) onto the circular section by using its top width ``b`` as the
  channel width and its hydraulic depth ``Dh = A/b`` as the flow depth.  It
  assumes a single sharp-crested shock, small-angle (linear) wave theory,
  no friction and a vertical-walled channel of width ``b``.  It is a quick
  screen for choosing simulation cases, not a prediction; the SPH
  simulation is the model.

Geometry functions accept floats or numpy arrays (broadcast elementwise) and
return a float for scalar input.  Bad input raises ``ValueError`` naming the
parameter, its value and the allowed range.

References
----------
* Chow, V. T. (1959). *Open-Channel Hydraulics*, McGraw-Hill, ch. 17
  (supercritical flow in channels of nonlinear alignment: Knapp-Ippen
  theory of standing waves in bends).
* Knapp, R. T. (1951). Design of channel curves for supercritical flow.
  *Trans. ASCE* 116, 296-325.
* Ippen, A. T. (1951). Mechanics of supercritical flow. *Trans. ASCE* 116,
  268-295.
* Hager, W. H. (2010). *Wastewater Hydraulics*, 2nd ed., Springer
  (circular-pipe Froude number ``Q / sqrt(g D h^4)``).
"""

from .screening import (
    OuterWallMaximum,
    screening_first_maximum_angle_rad,
    screening_onset_froude,
    screening_outer_wall_depth,
    screening_outer_wall_depth_profile,
    screening_predicts_helical,
    screening_shock_angle_rad,
)
from .section import flow_area, hydraulic_depth, hydraulic_radius, top_width, wetted_angle_rad, wetted_perimeter
from .uniform_flow import (
    GRAVITY,
    InflowState,
    classical_froude_number,
    discharge_from_froude,
    froude_number,
    mean_velocity,
    measured_froude_number,
    supercritical_threshold_fr0,
    uniform_inflow_state,
)

__all__ = [
    "GRAVITY",
    "wetted_angle_rad",
    "flow_area",
    "top_width",
    "wetted_perimeter",
    "hydraulic_radius",
    "hydraulic_depth",
    "froude_number",
    "measured_froude_number",
    "discharge_from_froude",
    "mean_velocity",
    "classical_froude_number",
    "supercritical_threshold_fr0",
    "InflowState",
    "uniform_inflow_state",
    "screening_shock_angle_rad",
    "screening_first_maximum_angle_rad",
    "screening_outer_wall_depth_profile",
    "OuterWallMaximum",
    "screening_outer_wall_depth",
    "screening_predicts_helical",
    "screening_onset_froude",
]
