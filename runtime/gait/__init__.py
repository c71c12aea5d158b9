"""Gait: footstep timing, variable-height CoM IS-MPC (thesis Ch. 4) and swing feet (pure)."""

from runtime.gait.generator import GaitGenerator, GaitReference, Trajectory, run_offline
from runtime.gait.mpc import VariableHeightMpc
from runtime.gait.params import GaitParams, MpcParams, SwingParams, TimingParams
from runtime.gait.plan import Footstep, FootstepPlan, PlanError, load_plan, plan_from_dict
from runtime.gait.schedule import DOUBLE, LEFT, RIGHT, GaitSchedule

__all__ = ["DOUBLE", "LEFT", "RIGHT", "Footstep", "FootstepPlan", "GaitGenerator", "GaitParams",
           "GaitReference", "GaitSchedule", "MpcParams", "PlanError", "SwingParams",
           "TimingParams", "Trajectory", "VariableHeightMpc", "load_plan", "plan_from_dict",
           "run_offline"]
