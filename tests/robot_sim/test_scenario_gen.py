"""Generated World of Stairs scenarios (robot_sim.scenario_gen, `stairs scenario generate`).

A user asks for a family and a seed and gets a scenario file the contract
accepts, of the kind named, the same every time for that seed, whose goal the
planner reaches on the ground-truth map.
"""

from __future__ import annotations

import importlib.util
import math
import sys
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from protocol.errors import InputError
from protocol.scenario import Patch, Scenario, load_scenario, parse_scenario
from robot_sim import scenario_gen, scenario_layout
from robot_sim.commands.scenario import check_capability, check_config, generate_scenario
from robot_sim.scenario_toml import scenario_toml
from runtime.cli import main
from runtime.planning.model import Goal
from runtime.planning.plan_message import result_document
from runtime.planning.planner import Planner

ROOT = Path(__file__).resolve().parents[2]
SEEDS = range(6)
FAMILIES = ("stairs-up", "stairs-up-down", "platforms", "mixed-tiled")


def _validator():
    """tests/planning/plan_validator.py: R1-R3 re-derived from the map by separate code."""
    spec = importlib.util.spec_from_file_location(
        "plan_validator", ROOT / "tests" / "planning" / "plan_validator.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("plan_validator", module)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def check():
    return check_config()


@pytest.fixture(scope="module")
def capability():
    """The shipped planner's capability contract: generated goals are reachable within it."""
    return check_capability()


@pytest.fixture(scope="module")
def generated(check, capability):
    """{(family, seed): Generated} for the families and seeds under test, as the CLI makes them."""
    return {(f, s): generate_scenario(f, s, check, capability=capability)
            for f in FAMILIES for s in SEEDS}


def _profile(scenario: Scenario, step: float = 0.001) -> tuple[np.ndarray, np.ndarray]:
    """Ground height along the straight line from the start to the goal (u [m], z [m])."""
    gx, gy = scenario.goal_position
    distance = math.hypot(gx, gy)
    # off the 0.1 mm grid the dimensions are drawn on: a sample exactly on the shared
    # edge of two treads may fall between their half-open boxes (by float round-off)
    u = np.append(np.arange(0.37 * step, distance, step), distance)
    return u, scenario.ground_height(gx * u / distance, gy * u / distance)


def _jumps(u: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where the profile changes height (u [m]) and by how much [m]."""
    where = np.flatnonzero(np.abs(np.diff(z)) > 1e-9)
    return u[where], np.diff(z)[where]


def _level_disc(scenario: Scenario, x: float, y: float, radius: float) -> np.ndarray:
    r = np.arange(-radius, radius + 1e-9, 0.005)
    dx, dy = np.meshgrid(r, r)
    inside = dx * dx + dy * dy <= radius * radius
    return scenario.ground_height(x + dx[inside], y + dy[inside])


def test_same_seed_same_scenario_other_seed_other(check):
    for family in (*FAMILIES, "mixed"):
        a = scenario_gen.generate(family, np.random.default_rng(11), check)
        b = scenario_gen.generate(family, np.random.default_rng(11), check)
        c = scenario_gen.generate(family, np.random.default_rng(12), check)
        assert a.document == b.document, family
        assert a.document != c.document, family


def test_cli_writes_the_same_file_for_a_seed(tmp_path, capsys):
    paths = [tmp_path / "a.toml", tmp_path / "b.toml", tmp_path / "c.toml"]
    for path, seed in zip(paths, (4, 4, 5), strict=True):
        assert main(["scenario", "generate", "--family", "platforms", "--seed", str(seed),
                     "--out", str(path)]) == 0
    assert paths[0].read_bytes() == paths[1].read_bytes()
    assert paths[0].read_bytes() != paths[2].read_bytes()
    out = capsys.readouterr().out
    assert "platforms seed 4" in out and str(paths[0]) in out
    scenario = load_scenario(paths[0])
    assert scenario.name == "platforms-4"
    assert scenario.map_source == "ground-truth"
    assert main(["scenario", "generate", "--family", "platforms", "--seed", "4", "--map",
                 "depth", "--out", str(paths[2])]) == 0
    assert load_scenario(paths[2]).map_source == "depth"


def test_files_are_contract_valid_and_read_back_exactly(generated, tmp_path):
    for (family, seed), g in generated.items():
        text = scenario_toml(g.document, ("a comment with \"quotes\"",))
        assert tomllib.loads(text) == g.document, (family, seed)
        path = tmp_path / f"{family}-{seed}.toml"
        path.write_text(text)
        loaded = load_scenario(path)
        assert loaded.patches == g.scenario.patches
        assert loaded.start == g.scenario.start
        assert loaded.goal_position == g.scenario.goal_position


def test_goals_ahead_beside_and_behind_one_to_two_metres(generated):
    seen = set()
    for (family, seed), g in generated.items():
        s = g.scenario
        gx, gy = s.goal_position
        assert s.start[:2] == (0.0, 0.0)
        assert 1.0 <= math.hypot(gx, gy) <= 2.0 + 1e-6, (family, seed)
        angle = math.degrees(math.remainder(math.atan2(gy, gx) - s.start[2], 2 * math.pi))
        expected = {"ahead": (0.0,), "beside": (90.0, -90.0), "behind": (180.0, -180.0)}
        bearing = g.info["bearing"]
        assert min(abs(angle - e) for e in expected[bearing]) <= 20.0 + 1e-6, (family, seed)
        seen.add(bearing)
    assert seen == {"ahead", "beside", "behind"}


def test_start_clear_of_risers_and_goal_on_a_patch_to_stand_on(generated):
    for (family, seed), g in generated.items():
        s = g.scenario
        assert np.all(_level_disc(s, 0.0, 0.0, scenario_layout.START_CLEARANCE) == 0.0), (
            family, seed)
        goal = _level_disc(s, *s.goal_position, scenario_layout.GOAL_STAND_RADIUS)
        assert np.ptp(goal) == 0.0, (family, seed)


def test_stairs_up_full_width_risers_1_to_4_cm_treads_20_to_60_cm(generated):
    for seed in SEEDS:
        s = generated[("stairs-up", seed)].scenario
        u, z = _profile(s)
        at, rise = _jumps(u, z)
        assert len(rise) >= 1
        assert np.all((rise >= 0.01 - 1e-6) & (rise <= 0.04 + 1e-6)), rise
        treads = np.diff(at)
        assert np.all((treads >= 0.20 - 0.002) & (treads <= 0.60 + 0.002)), treads
        assert z[-1] == pytest.approx(rise.sum()) and z[-1] == z.max()  # goal on top
        assert min(p.size[1] for p in s.patches) >= 0.8  # full width: both feet and more


def test_stairs_up_down_climbs_and_comes_back_to_the_floor(generated):
    for seed in SEEDS:
        s = generated[("stairs-up-down", seed)].scenario
        u, z = _profile(s)
        at, rise = _jumps(u, z)
        assert np.all((np.abs(rise) >= 0.01 - 1e-6) & (np.abs(rise) <= 0.04 + 1e-6)), rise
        top = int(np.argmax(np.cumsum(rise)))
        assert np.all(rise[:top + 1] > 0) and np.all(rise[top + 1:] < 0), rise
        assert len(rise) > top + 1  # there is a way down
        treads = np.diff(at)
        assert np.all((treads >= 0.20 - 0.002) & (treads <= 0.60 + 0.002)), treads
        assert z[-1] == 0.0
        assert min(p.size[1] for p in s.patches) >= 2.0


def test_platforms_taller_than_dz_max_stand_in_the_way(generated, check):
    for seed in SEEDS:
        s = generated[("platforms", seed)].scenario
        assert all(p.height > check.feasibility.dz_max for p in s.patches)
        _, z = _profile(s)
        assert z.max() > check.feasibility.dz_max, "the straight line crosses a platform"
        assert z[0] == z[-1] == 0.0


def _edge_probes(patch: Patch, out: float = 0.002) -> list[tuple[float, float]]:
    """Points ``out`` [m] outside the middle of each edge of a patch."""
    c, s = math.cos(patch.yaw), math.sin(patch.yaw)
    hx, hy = patch.size[0] / 2 + out, patch.size[1] / 2 + out
    return [(patch.center[0] + c * du - s * dv, patch.center[1] + s * du + c * dv)
            for du, dv in ((hx, 0.0), (-hx, 0.0), (0.0, hy), (0.0, -hy))]


def test_mixed_has_boxes_standing_on_steps(generated):
    for seed in SEEDS:
        g = generated[("mixed-tiled", seed)]
        s = g.scenario
        on_steps = [p for p in s.patches
                    if any(0.0 < float(s.ground_height(x, y)) < p.height
                           for x, y in _edge_probes(p))
                    and float(s.ground_height(*p.center)) == p.height]
        assert len(on_steps) >= len(g.info["boxes"]) >= 1, seed
        assert any(abs(r) > 0 for r in g.info["risers_m"])


def test_mixed_is_the_same_world_with_boxes_overlapping_their_steps(check, capability, tmp_path,
                                                                   capsys):
    """`mixed` writes boxes on steps as DESIGN 4.2 allows; `mixed-tiled` the same without overlaps."""
    for seed in (1, 2):
        mixed = generate_scenario("mixed", seed, check, capability=capability)
        tiled = generate_scenario("mixed-tiled", seed, check, capability=capability)
        patches = tuple(Patch(tuple(p["center"]), tuple(p["size"]), p["height"], p["yaw"])
                        for p in mixed.document["patch"])
        union = replace(tiled.scenario, patches=patches)  # each point: the highest top over it
        xs, ys = np.meshgrid(np.linspace(-2.5, 2.5, 501), np.linspace(-2.5, 2.5, 501))
        np.testing.assert_array_equal(union.ground_height(xs, ys),
                                      tiled.scenario.ground_height(xs, ys))
        assert len(patches) < len(tiled.scenario.patches)  # the treads under boxes are whole
        out = tmp_path / f"mixed-{seed}.toml"
        code = main(["scenario", "generate", "--family", "mixed", "--seed", str(seed), "--out",
                     str(out)])
        err = capsys.readouterr().err
        if mixed.scenario is None:  # the contract does not take overlapping boxes (yet)
            assert code == 2
            assert len(err.strip().splitlines()) == 1 and "mixed-tiled" in err, err
            assert not out.exists()
        else:
            assert code == 0, err
            written = load_scenario(out)
            np.testing.assert_array_equal(written.ground_height(xs, ys),
                                          tiled.scenario.ground_height(xs, ys))


def test_the_planner_reaches_every_goal(generated, check, tmp_path):
    """A plan from the written file, each step re-checked against R1-R3 by separate code."""
    validator = _validator()
    limits = validator.Limits(length=check.foot.length, width=check.foot.width,
                              dz_max=check.feasibility.dz_max, h_min=check.feasibility.h_min,
                              h_max=check.feasibility.h_max)
    for family in FAMILIES:
        for seed in SEEDS[:1]:
            path = tmp_path / f"{family}-{seed}.toml"
            path.write_text(scenario_toml(generated[(family, seed)].document))
            scenario = load_scenario(path)
            grid = scenario.rasterise()
            planner = Planner(grid, check)
            gx, gy = scenario.goal_position
            result = planner.plan(planner.start_stance(*scenario.start),
                                  Goal(gx, gy, scenario.goal_radius), seed=0)
            assert result.ok, (family, seed, result.reason)
            problems = validator.violations(result_document(result, check.foot), grid, limits,
                                            goal=(gx, gy, scenario.goal_radius))
            assert problems == [], (family, seed, problems[:3])


def test_unreachable_families_are_an_error_not_a_hang(check):
    """Eq. 3.2 alone never crosses a full-width riser: the generator gives up, naming it."""
    thesis = scenario_gen.reachability_config(check, "thesis")
    quick = replace(thesis, rrt=replace(thesis.rrt, i_max=300))
    with pytest.raises(scenario_gen.GenerationError, match="stairs-up"):
        scenario_gen.generate("stairs-up", np.random.default_rng(0), quick)


@pytest.mark.parametrize(("argv", "needle"), [
    (["--family", "spiral", "--seed", "1"], "invalid choice: 'spiral'"),
    (["--family", "platforms", "--seed", "-1"], "--seed: must be >= 0"),
    (["--family", "platforms", "--seed", "one"], "invalid int value: 'one'"),
    (["--family", "platforms", "--seed", "1", "--map", "lidar"], "invalid choice: 'lidar'"),
])
def test_bad_family_or_seed_is_a_one_line_error(tmp_path, capsys, argv, needle):
    out = tmp_path / "s.toml"
    try:
        code = main(["scenario", "generate", *argv, "--out", str(out)])
    except SystemExit as exc:  # argparse's own errors exit from the parser
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and needle in err, err
    assert not out.exists()


def test_bad_family_in_the_api_names_the_field():
    with pytest.raises(InputError, match="family: unknown family 'spiral'"):
        scenario_gen.generate("spiral", np.random.default_rng(0), None)
    with pytest.raises(InputError, match="map: must be one of"):
        scenario_gen.generate("platforms", np.random.default_rng(0), None, map_source="lidar")


def test_the_document_is_what_parse_scenario_accepts(generated):
    for g in generated.values():
        assert parse_scenario(g.document).patches == g.scenario.patches
