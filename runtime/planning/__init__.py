"""RRT footstep planner for a World of Stairs (thesis Ch. 3), anytime and A* variants.

Pure: an elevation map and a configuration in, footsteps out. See
:class:`runtime.planning.planner.Planner`.
"""

from runtime.planning.config import PlannerConfig
from runtime.planning.model import FootPose, Footstep, Goal, PlanResult, PlanStats, Stance, Tree
from runtime.planning.planner import Planner, plan_footsteps

__all__ = ["FootPose", "Footstep", "Goal", "PlanResult", "PlanStats", "Planner",
           "PlannerConfig", "Stance", "Tree", "plan_footsteps"]
