"""Scene builders: each module defines one frozen dataclass with its defaults and ``build``."""

from .dam_break import DamBreak2D
from .dam_break_obstacle import DamBreakObstacle
from .tank import HydrostaticTank

SCENES = {cls.name: cls for cls in (HydrostaticTank, DamBreak2D, DamBreakObstacle)}

__all__ = ["SCENES", "HydrostaticTank", "DamBreak2D", "DamBreakObstacle"]
