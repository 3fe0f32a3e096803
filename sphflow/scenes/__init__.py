"""Scene builders: each module defines one frozen dataclass with its defaults and ``build``."""

from .channel_2d import Channel2D
from .dam_break import DamBreak2D
from .dam_break_obstacle import DamBreakObstacle
from .pipe_bend import PipeBend
from .straight_pipe import StraightPipe
from .tank import HydrostaticTank

SCENES = {cls.name: cls for cls in (HydrostaticTank, DamBreak2D, DamBreakObstacle, PipeBend, StraightPipe, Channel2D)}

__all__ = ["SCENES", "HydrostaticTank", "DamBreak2D", "DamBreakObstacle", "PipeBend", "StraightPipe", "Channel2D"]
