"""RRT footstep planner for a World of Stairs (thesis Ch. 3), anytime and A* variants.

Pure: an elevation map and a configuration in, footsteps out. See
:class:`runtime.planning.planner.Planner`.
"""

from runtime.planning.jit_cache import drop_stale_caches

drop_stale_caches()  # before any kernel loads its cached code (see runtime.planning.jit_cache)

from runtime.planning.config import PlannerConfig  # noqa: E402
from runtime.planning.model import (  # noqa: E402
    FootPose,
    Footstep,
    Goal,
    PlanResult,
    PlanStats,
    Stance,
    Tree,
)
from runtime.planning.planner import Planner, plan_footsteps  # noqa: E402

__all__ = ["FootPose", "Footstep", "Goal", "PlanResult", "PlanStats", "Planner",
           "PlannerConfig", "Stance", "Tree", "plan_footsteps"]
