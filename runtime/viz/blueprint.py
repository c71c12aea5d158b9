"""The viewer's default layout: what an operator sees when the recording opens.

Left, the 3D world: elevation map, planner tree, planned footsteps and swing
paths, the robot (its URDF model posed by its own state estimate), its CoM,
ZMP and feet, and the depth camera's frustum. Right, the depth image, then
CoM and ZMP against time in x, y and z (as the thesis plots them, Fig. 5.4),
then the event log. The time panel follows the robot's ``sim_time``.
"""

from __future__ import annotations

import rerun.blueprint as rrb

SIM_TIMELINE = "sim_time"
WORLD = "/world"
DEPTH_IMAGE = "/world/camera/image"
EVENTS = "/log"
AXES = ("x", "y", "z")


def plot_entities(axis: str) -> list[str]:
    """The CoM and ZMP time series of one axis."""
    return [f"/plots/com/{axis}", f"/plots/zmp/{axis}"]


def default_blueprint(robot_entity: str | None = None) -> rrb.Blueprint:
    """The layout above; ``robot_entity`` is the URDF model's root (its collision shapes hidden)."""
    world_contents = [f"+ {WORLD}/**", f"- {WORLD}/robot/skeleton"]
    if robot_entity is not None:
        world_contents.append(f"- {robot_entity}/collision_geometries/**")
    plots = [rrb.TimeSeriesView(name=f"CoM and ZMP {axis} [m]", origin="/plots",
                                contents=plot_entities(axis)) for axis in AXES]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="World", origin=WORLD, contents=world_contents),
            rrb.Vertical(
                rrb.Spatial2DView(name="Depth camera", origin=DEPTH_IMAGE),
                *plots,
                rrb.TextLogView(name="Events", origin=EVENTS),
                row_shares=[3, 2, 2, 2, 2],
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline=SIM_TIMELINE),
        collapse_panels=False,
    )
