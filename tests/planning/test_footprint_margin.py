"""R2 on a grown sole: with a margin, no footstep comes closer than it to another level."""

import pytest
from plan_validator import cells_under
from planning_helpers import load

from runtime.config import load_config
from runtime.planning.config import PlannerConfig
from runtime.planning.model import Goal
from runtime.planning.planner import Planner


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_footsteps_keep_the_margin_from_every_edge(seed):
    scenario = load("stair-climbing-unknown")  # lanes of 2 cm steps: many edges
    grid = scenario.rasterise()
    margin = 0.005  # config/planner.toml's value for maps from depth
    config = load_config(PlannerConfig, None, [f"feasibility.footprint_margin={margin}"])
    planner = Planner(grid, config)
    gx, gy = scenario.goal_position
    result = planner.plan(planner.start_stance(*scenario.start), Goal(gx, gy, 0.1), seed=seed)
    assert result.ok, result.reason
    for step in result.footsteps:
        # every cell the sole grown by the margin overlaps (centre within half a cell)
        cells = cells_under(grid, step.x, step.y, step.yaw,
                            config.foot.length + 2 * margin + grid.resolution,
                            config.foot.width + 2 * margin + grid.resolution)
        heights = {round(h, 6) for _, _, h in cells}
        assert heights == {round(step.z, 6)}, (step, heights)
