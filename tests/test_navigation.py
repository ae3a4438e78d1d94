"""Navigation strategies: the shared grid search, plans, the potential field, full runs."""

import math
import os

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra as csgraph_dijkstra

import config
import flocking_sim as fs
import navigation as nv
from navigation import NavigationError
from obstacles import ObstacleSet

SCENARIOS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                         "experiments", "scenarios")


def scenario(name, **overrides):
    return config.load_config(os.path.join(SCENARIOS, f"{name}.toml"), overrides=overrides)


# --------------------------------------------------------------------------------------
# One search, two algorithms
# --------------------------------------------------------------------------------------
def _random_grid(seed, shape=(40, 60), density=0.3):
    rng = np.random.default_rng(seed)
    free = rng.random(shape) > density
    free[:3, :3] = free[-3:, -3:] = True              # room round the start and the goal
    return free, (0, 0), (shape[0] - 1, shape[1] - 1)


def _maze_grid():
    free = np.ones((41, 41), dtype=bool)
    for k, row in enumerate(range(5, 40, 6)):
        free[row, :] = False                      # a wall with a gap at alternate ends
        if k % 2:
            free[row, 1:3] = True
        else:
            free[row, -3:-1] = True
    return free, (0, 0), (40, 40)


def _default_grid():
    cfg = config.load_config()
    grid = nv.occupancy_grid(ObstacleSet.from_vertices(cfg.obstacles), cfg.arena,
                             cfg.grid_resolution, cfg.radius + cfg.planner_margin)
    start = grid.cells(np.array([[2.4, 8.0]]))[0]
    goal = grid.cells(np.array([cfg.target]))[0]
    return grid.free, tuple(start), tuple(goal)


GRIDS = {
    "empty": (np.ones((30, 45), dtype=bool), (2, 3), (27, 40)),
    **{f"random{seed}": _random_grid(seed, density=0.2) for seed in range(4)},
    "random_blocked": _random_grid(0, density=0.45),
    "maze": _maze_grid(),
    "default scenario": _default_grid(),
}


def _reference_cost(free, start, goal):
    """Shortest 8-connected path length by scipy's Dijkstra on the same graph (no corner cutting)."""
    rows, cols = free.shape
    src, dst, w = [], [], []
    for r in range(rows):
        for c in range(cols):
            if not free[r, c]:
                continue
            for dr, dc, length in nv._MOVES:
                rr, cc = r + dr, c + dc
                if 0 <= rr < rows and 0 <= cc < cols and free[rr, cc]:
                    if dr and dc and not (free[r, cc] and free[rr, c]):
                        continue
                    src.append(r * cols + c)
                    dst.append(rr * cols + cc)
                    w.append(length)
    graph = csr_matrix((w, (src, dst)), shape=(rows * cols, rows * cols))
    return csgraph_dijkstra(graph, indices=start[0] * cols + start[1])[goal[0] * cols + goal[1]]


def _check_path(free, cells, start, goal):
    assert tuple(cells[0]) == tuple(start) and tuple(cells[-1]) == tuple(goal)
    assert free[cells[:, 0], cells[:, 1]].all()
    steps = np.diff(cells, axis=0)
    assert np.abs(steps).max() == 1 and (np.abs(steps).sum(axis=1) > 0).all()
    for (r, c), (dr, dc) in zip(cells[:-1], steps):
        if dr and dc:                                   # no blocked corner cut
            assert free[r + dr, c] and free[r, c + dc]
    return float(np.sum(np.where(np.abs(steps).sum(axis=1) == 2, math.sqrt(2), 1.0)))


@pytest.mark.parametrize("name", list(GRIDS))
def test_dijkstra_and_astar_same_cost_and_astar_expands_no_more(name):
    free, start, goal = GRIDS[name]
    d = nv.grid_search(free, start, goal, heuristic=None)
    a = nv.grid_search(free, start, goal, heuristic="octile")
    reference = _reference_cost(free, start, goal)
    if name == "random_blocked":                      # the one grid with no path
        assert math.isinf(reference) and not d.found and not a.found
        return
    assert math.isfinite(reference), f"{name} should have a path"
    assert d.found and a.found
    assert d.cost == pytest.approx(reference, abs=1e-9)
    assert a.cost == pytest.approx(reference, abs=1e-9)
    assert _check_path(free, d.cells, start, goal) == pytest.approx(d.cost)
    assert _check_path(free, a.cells, start, goal) == pytest.approx(a.cost)
    assert a.expanded <= d.expanded


def test_open_grid_cost_is_the_octile_distance_and_astar_goes_straight():
    free = np.ones((50, 80), dtype=bool)
    d = nv.grid_search(free, (3, 4), (40, 70), resolution=0.1)
    a = nv.grid_search(free, (3, 4), (40, 70), resolution=0.1, heuristic="octile")
    assert d.cost == pytest.approx(0.1 * nv.octile(37, 66))
    assert a.cost == pytest.approx(d.cost)
    assert a.expanded == len(a.cells) < d.expanded / 10


def test_search_reports_unreachable_goal():
    free = np.ones((10, 10), dtype=bool)
    free[5, :] = False
    result = nv.grid_search(free, (0, 0), (9, 9), heuristic="octile")
    assert not result.found and math.isinf(result.cost)
    with pytest.raises(ValueError, match="goal cell"):
        nv.grid_search(free, (0, 0), (5, 5))


# --------------------------------------------------------------------------------------
# Plans for scenarios
# --------------------------------------------------------------------------------------
def _polyline_samples(points, spacing=0.01):
    out = [points[:1]]
    for a, b in zip(points[:-1], points[1:]):
        k = max(int(np.ceil(np.linalg.norm(b - a) / spacing)), 1)
        out.append(a + np.linspace(0, 1, k + 1)[1:, None] * (b - a))
    return np.concatenate(out)


@pytest.mark.parametrize("name", ["paper_default", "wall_gap", "maze", "cluttered", "corridor"])
def test_plans_keep_at_least_a_radius_from_obstacles_and_walls(name):
    cfg = scenario(name)
    obs = ObstacleSet.from_vertices(cfg.obstacles)
    plans = {alg: nv.plan_route(cfg, obs, alg) for alg in ("dijkstra", "astar")}
    assert plans["astar"].cost == pytest.approx(plans["dijkstra"].cost, abs=1e-9)
    assert plans["astar"].expanded <= plans["dijkstra"].expanded
    for plan in plans.values():
        np.testing.assert_array_equal(plan.waypoints[-1], cfg.target)
        assert len(plan.waypoints) <= 10
        grid_path = nv.clearance_at(_polyline_samples(plan.path[1:-1]), obs, cfg.arena)
        pruned = nv.clearance_at(_polyline_samples(plan.waypoints), obs, cfg.arena)
        assert grid_path.min() >= plan.grid.path_clearance - 1e-9
        assert pruned.min() >= cfg.radius
        length = np.linalg.norm(np.diff(plan.waypoints, axis=0), axis=1).sum()
        assert length <= plan.cost + 2 * cfg.grid_resolution   # pruning only shortens


def test_wall_gap_plan_goes_through_the_gap():
    cfg = scenario("wall_gap")
    for alg in ("dijkstra", "astar"):
        plan = nv.plan_route(cfg, algorithm=alg)
        crossing = plan.path[np.argmin(np.abs(plan.path[:, 1] - 5.0))]
        assert 7.0 + cfg.radius <= crossing[0] <= 8.4 - cfg.radius


def test_unreachable_target_is_an_error_before_the_run(capsys, tmp_path):
    cfg = config.load_config(overrides={
        "strategy": "astar", "obstacles": [[0.0, 4.8, 10.0, 0.4]], "target": [5.0, 2.0],
        "start_region": [0.4, 4.4, 6.4, 9.6]})
    for alg in ("dijkstra", "astar"):
        with pytest.raises(NavigationError, match=r"target: \(5, 2\) is unreachable from "
                                                  r"the start \(2.4, 8\)"):
            fs.make_world(cfg.replace(strategy=alg))
    path = tmp_path / "blocked.toml"
    path.write_text('obstacles = [[0.0, 4.8, 10.0, 0.4]]\ntarget = [5.0, 2.0]\n'
                    'start_region = [0.4, 4.4, 6.4, 9.6]\n')
    assert fs.main(["--scenario", str(path), "--strategy", "dijkstra", "--no-video"]) == 2
    err = capsys.readouterr().err
    # The message names the file that set the target, then what is wrong.
    assert err.startswith(f"error: {path}: target: (5, 2) is unreachable")
    assert err.count("\n") == 1


def test_target_inside_an_inflated_obstacle_names_it():
    # 0.15 m from obstacles[1]: far enough for a robot (radius 0.105), not for the planner.
    cfg = config.load_config(overrides={
        "strategy": "astar", "obstacles": [[1.0, 1.0, 1.0, 1.0], [6.0, 1.0, 1.0, 2.0]],
        "target": [7.15, 2.0]})
    with pytest.raises(NavigationError, match=r"target: \(7.15, 2\) lies inside obstacles\[1\] "
                                              r"inflated by 0.205 m"):
        fs.make_world(cfg)
    near_wall = cfg.replace(obstacles=[], target=[9.85, 5.0])
    with pytest.raises(NavigationError, match="lies inside the arena wall inflated"):
        nv.plan_route(near_wall)


def test_a_clear_target_on_a_too_coarse_grid_blames_the_grid():
    cfg = config.load_config(overrides={"strategy": "dijkstra", "grid_resolution": 20.0})
    with pytest.raises(NavigationError, match=r"no free cell of the 20 m grid.*lower "
                                              r"grid_resolution") as info:
        fs.make_world(cfg)
    assert "obstacles[" not in str(info.value)


def test_start_region_inside_the_inflated_walls_is_an_error():
    cfg = config.load_config(overrides={"strategy": "dijkstra", "obstacles": [],
                                        "start_region": [0.1, 0.2, 0.5, 9.5]})
    with pytest.raises(NavigationError, match=r"start_region: .* has no free grid cell"):
        fs.make_world(cfg)


def test_start_moves_to_the_nearest_free_cell_of_the_start_region():
    # The start region's centre is inside an obstacle; the rest of the region is free.
    cfg = config.load_config(overrides={"obstacles": [[2.0, 7.6, 0.8, 0.8]]})
    plan = nv.plan_route(cfg)
    sx0, sx1, sy0, sy1 = cfg.start_region
    assert sx0 <= plan.start[0] <= sx1 and sy0 <= plan.start[1] <= sy1
    assert nv.clearance_at(plan.start[None], ObstacleSet.from_vertices(cfg.obstacles),
                           cfg.arena)[0] >= cfg.radius + cfg.planner_margin


def test_planned_route_waits_for_the_gap_instead_of_cutting_through_the_wall():
    cfg = scenario("wall_gap", strategy="astar")
    strategy = nv.make_strategy(cfg)
    gaps = np.linalg.norm(np.diff(strategy.points, axis=0), axis=1)
    assert gaps.max() <= cfg.sensing_range + 1e-9                # subdivided to be seen
    gap = int(np.argmax(strategy.points[:, 1] < 5.0))          # first waypoint below the wall
    pos = np.array([[5.0, 5.6], [7.7, 5.6], [7.7, 4.0]])
    nav = np.full(3, gap - 1)
    for _ in range(5):
        attractor, nav = strategy.attractors(pos, nav)
    # Above the wall, within sensing range of the waypoint below the gap but without
    # line of sight to it: keep heading for the gap.
    assert nav[0] == gap - 1 and attractor[0, 1] > 5.2
    # In the gap the robot sees the waypoint below it; below the wall it sees one more.
    assert nav[1] == gap and nav[2] == gap + 1 and attractor[2, 1] < 4.8


def test_flow_field_leads_every_reachable_cell_to_the_target():
    cfg = scenario("cluttered", strategy="dijkstra")
    strategy = nv.make_strategy(cfg)
    grid, flow = strategy.plan.grid, strategy.flow
    goal = strategy.plan.cells[-1]
    goal_flat = goal[0] * grid.shape[1] + goal[1]
    start = np.flatnonzero(flow.ahead >= 0)
    assert flow.ahead[goal_flat] == goal_flat
    cell = start.copy()
    for _ in range(grid.shape[0] * grid.shape[1] // 5):
        cell = flow.ahead[cell]
    assert (cell == goal_flat).all()
    s = strategy.plan.cells[0]
    assert np.isfinite(flow.cost[s[0], s[1]]) and flow.ahead[s[0] * grid.shape[1] + s[1]] >= 0


def test_robot_that_cannot_see_its_waypoint_follows_the_flow_round_the_corner():
    cfg = scenario("cluttered", strategy="dijkstra")
    strategy = nv.make_strategy(cfg)
    obs = ObstacleSet.from_vertices(cfg.obstacles)
    # Above obstacles[3] with the waypoint hidden behind its corner (seen in a run).
    pos = np.array([[3.59, 7.1]])
    hidden = int(np.argmin(np.linalg.norm(strategy.points - [3.35, 5.35], axis=1)))
    attractor, nav = strategy.attractors(pos, np.array([hidden]))
    assert nav[0] == hidden
    assert not np.allclose(attractor[0], strategy.points[hidden])
    assert np.linalg.norm(attractor[0] - pos[0]) < 1.0
    assert nv.segments_clear(pos[0], attractor, obs, cfg.arena, cfg.radius, 0.01).all()


def test_planned_strategy_is_built_once_per_geometry():
    cfg = config.load_config(overrides={"strategy": "astar"})
    assert nv.make_strategy(cfg) is nv.make_strategy(cfg.replace(robots=5))
    assert nv.make_strategy(cfg) is not nv.make_strategy(cfg.replace(planner_margin=0.2))


# --------------------------------------------------------------------------------------
# Potential field
# --------------------------------------------------------------------------------------
def _field(**overrides):
    cfg = config.load_config(overrides={"strategy": "potential_field", **overrides})
    return cfg, nv.make_strategy(cfg)


def test_field_in_the_open_points_at_the_target():
    cfg, pf = _field(obstacles=[])
    pos = np.array([[5.0, 5.0], [2.0, 8.0]])
    attractor, _ = pf.attractors(pos, pf.init(pos))
    np.testing.assert_allclose(attractor, [cfg.target, cfg.target])


def test_field_repels_from_obstacles_and_walls():
    cfg, pf = _field(obstacles=[[4.0, 4.0, 2.0, 2.0]], target=[5.0, 9.0])
    pos = np.array([[5.0, 3.7],      # just below the block, target straight above it
                    [0.4, 5.0],      # near the left wall, target up and right
                    [4.6, 6.3]])     # just above the block
    force, repelled = pf.force(pos)
    assert repelled.all()
    assert force[0, 1] < 0                       # pushed back down, away from the block
    assert force[1, 0] > 0.5                     # pushed off the wall
    assert force[2, 1] > 1.0                     # attraction and repulsion agree


def test_a_stalled_robot_follows_the_boundary_on_its_left_until_it_is_past():
    # A wall between the robot and the target; the robot is held still, so it stalls.
    cfg, pf = _field(obstacles=[[2.0, 4.8, 6.0, 0.4]], target=[5.0, 2.0],
                     start_region=[0.4, 9.6, 6.4, 9.6])
    pos = np.array([[5.0, 5.9], [5.0, 1.0]])     # the second one is near the target
    nav = pf.init(pos)
    steps = int(round(cfg.pf_stall_time / cfg.dt))
    for _ in range(steps + 2):
        attractor, nav = pf.attractors(pos, nav)
    assert nav.escapes.tolist() == [1, 0]
    assert nav.follow_left[0] > 0 and nav.follow_left[1] == 0
    # Along the wall top (the wall on its left: heading -x), a little towards the
    # follow distance (0.7 m off the wall, the follow distance 0.5 m).
    heading = (attractor[0] - pos[0]) / np.linalg.norm(attractor[0] - pos[0])
    np.testing.assert_allclose(heading, np.array([-1.0, -0.4]) / np.hypot(1.0, 0.4))
    # Same state, same attractors; the per-robot state indexes like an array.
    again, nav_again = pf.attractors(pos, nav)
    np.testing.assert_array_equal(again, attractor)
    assert len(nav) == 2 and nav[[1, 0]].escapes.tolist() == [0, 1]
    # Past the wall's end, nearer the target along the way than where it stalled and
    # with a clear way ahead, it follows the field again.
    past = np.array([[1.5, 4.0], [5.0, 1.0]])
    _, nav = pf.attractors(past, nav)
    assert nav.follow_left.tolist() == [0.0, 0.0]
    assert nav.escapes.tolist() == [1, 0]


def test_the_field_leads_round_obstacles_where_the_target_is_out_of_sight():
    """Behind a wall the attraction follows the grid's shortest path (no local minimum);
    with the target in sight it points straight at it, as the classic field."""
    cfg, pf = _field(obstacles=[[2.0, 4.8, 6.0, 0.4]], target=[5.0, 2.0],
                     start_region=[0.4, 9.6, 6.4, 9.6])
    behind, in_sight = np.array([[3.5, 6.5]]), np.array([[6.5, 3.5]])
    towards = pf.way.towards(behind, pf.target - behind)[0]
    assert towards[0] < 0                         # round the wall's nearer (left) end
    np.testing.assert_array_equal(pf.way.towards(in_sight, pf.target - in_sight),
                                  pf.target - in_sight)
    assert pf.way.to_go(pf.way.grid.cells(behind), np.array([3.0]))[0] > np.linalg.norm(
        pf.target - behind)


def test_robots_queued_behind_others_never_count_as_stalled():
    """Held still in a line towards the target, only the head of the queue (with nobody
    ahead) stalls: the others wait their turn."""
    cfg, pf = _field(obstacles=[[6.0, 0.0, 0.3, 10.0]], target=[8.0, 5.0])
    pos = np.array([[5.4, 5.0], [5.0, 5.0], [4.6, 5.0], [4.2, 5.0]])
    nav = pf.init(pos)
    for _ in range(int(1.5 * cfg.pf_stall_time / cfg.dt)):
        _, nav = pf.attractors(pos, nav)
    assert nav.escapes.tolist() == [1, 0, 0, 0]


def test_robots_crowding_the_target_never_count_as_stalled():
    cfg, pf = _field(obstacles=[])
    pos = np.array(cfg.target) + np.array([[0.5, 0.0], [0.0, -1.0], [-1.2, 0.3]])
    nav = pf.init(pos)
    for _ in range(int(2 * cfg.pf_stall_time / cfg.dt)):
        _, nav = pf.attractors(pos, nav)
    assert nav.escapes.sum() == 0


@pytest.mark.parametrize("strategy", ["potential_field", "dijkstra", "astar"])
def test_permuting_robots_permutes_attractors_and_state(strategy):
    cfg = scenario("cluttered", strategy=strategy, robots=12)
    world = fs.make_world(cfg)
    state = fs.init_state(cfg, world, np.random.default_rng(3))
    perm = np.random.default_rng(4).permutation(cfg.robots)
    pos, nav = state.pos, world.strategy.init(state.pos)
    pos_p, nav_p = pos[perm], world.strategy.init(pos[perm])
    for _ in range(int(1.5 * cfg.pf_stall_time / cfg.dt)):   # long enough for escapes
        a, nav = world.strategy.attractors(pos, nav)
        a_p, nav_p = world.strategy.attractors(pos_p, nav_p)
    np.testing.assert_array_equal(a_p, a[perm])
    if strategy == "potential_field":
        assert nav.escapes.sum() > 0                # robots that never move stall
        np.testing.assert_array_equal(nav_p.follow_left, nav[perm].follow_left)
        np.testing.assert_array_equal(nav_p.hit, nav[perm].hit)
    else:
        np.testing.assert_array_equal(nav_p, nav[perm])


# --------------------------------------------------------------------------------------
# Choosing a strategy
# --------------------------------------------------------------------------------------
def test_strategy_names_and_help():
    assert set(nv.strategy_names()) == {"waypoints", "reactive", "potential_field", "dijkstra",
                                        "astar", "none", "rendezvous"}
    with pytest.raises(NavigationError, match="choose one of reactive, waypoints, potential_field, dijkstra, astar, none, rendezvous"):
        nv.make_strategy(config.load_config(overrides={"strategy": "bug2"}))


def test_every_strategy_reads_only_config_fields():
    fields = set(config.SCHEMA)
    for entry in nv.STRATEGIES.entries():
        assert set(entry.meta["reads"]) <= fields, entry.name


def test_strategy_help_on_the_command_line(capsys):
    assert fs.main(["--strategy", "help"]) == 0
    out = capsys.readouterr().out
    for name in nv.strategy_names():
        assert name in out


# --------------------------------------------------------------------------------------
# Full runs (slow-ish: about 5 to 15 s each)
# --------------------------------------------------------------------------------------
# One full run per strategy: the reactive one's are in tests/test_sim.py (from random
# starts, 5 to 100 robots); dijkstra and astar make plans of the same cost (above) and
# follow them with the same code, so one runs the default scenario and the other the
# wall with a gap. experiments/statistical_checks.py runs every strategy in both.
@pytest.mark.parametrize("strategy", ["waypoints", "potential_field", "dijkstra"])
def test_each_strategy_reaches_the_target_in_the_default_scenario(strategy):
    check_strategy_run(config.load_config(overrides={"robots": 20, "strategy": strategy}))


@pytest.mark.parametrize("strategy", ["astar"])
def test_planners_solve_the_wall_with_a_gap(strategy):
    check_strategy_run(scenario("wall_gap", robots=20, strategy=strategy))


def check_strategy_run(cfg):
    """The run reaches the target and nothing collides; returns its summary."""
    summary = fs.run(cfg, record=False).summary
    assert summary["success"], summary
    assert summary["violations"] == 0
    return summary


@pytest.mark.parametrize("robots", [30, 3000])
def test_lost_robots_take_up_the_route_at_the_first_later_point_they_sense(robots):
    """The lookups of RouteStrategy (a k-d tree, or every point tested) give what a loop
    over every route point gives, on robots scattered round the route, some exactly at
    sensing range: the first later point sensed, and the latest point sensed at all."""
    cfg = config.load_config(overrides=config.scaled_overrides(robots) if robots > 100 else None)
    strategy = fs.make_world(cfg).strategy
    points, reach = strategy.points, strategy.sensing_range
    rng = np.random.default_rng(robots)
    near = np.take(points, rng.integers(0, len(points), 400), axis=0)
    angle = rng.uniform(0, 2 * np.pi, 400)
    radius = np.where(rng.random(400) < 0.2, reach, rng.uniform(0, 1.5 * reach, 400))
    pos = near + radius[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])
    after = rng.integers(0, len(points), 400)
    for latest in (False, True):
        got = strategy._sensed_after(pos, after, latest=latest)
        # Both ways of looking it up: the k-d tree and every point tested.
        assert np.array_equal(strategy._sensed_after(pos, after, latest, direct=False), got)
        assert np.array_equal(strategy._sensed_after(pos, after, latest, direct=True), got)
        expected = np.full(400, len(points))
        for i in range(400):
            order = range(len(points) - 1, -1, -1) if latest else range(after[i] + 1, len(points))
            for k in order:
                d = (pos[i] - points[k]) ** 2
                if strategy.strengths[k] / (d[0] + d[1]) >= strategy.threshold:
                    expected[i] = k
                    break
        assert np.array_equal(got, expected)
        assert (expected < len(points)).sum() > 50 and (expected == len(points)).sum() > 20


def test_a_robot_carried_past_its_landmarks_takes_the_route_up_again():
    """A robot heading for the target that no longer senses it, and senses no later
    point: with LANDMARK_RECOVERY "any" it homes on the latest landmark it senses (and
    moves on along the route from there); with "later" it has nothing to steer by."""
    cfg = config.load_config(overrides={"landmark_recovery": "any"})
    strategy = fs.make_world(cfg).strategy
    points, last = strategy.points, len(strategy.points) - 1
    pos = points[1:2] + [[0.0, 0.3]]               # beside landmark 1, far from the target
    assert strategy.readings(pos, np.array([last]))[0] < strategy.threshold
    attractor, nav = strategy.attractors(pos, np.array([last]))
    sensed = np.flatnonzero(strategy.readings(np.repeat(pos, last + 1, axis=0),
                                              np.arange(last + 1)) >= strategy.threshold)
    assert nav[0] == sensed.max() < last
    assert np.array_equal(attractor[0], points[nav[0]])
    later = fs.make_world(cfg.replace(landmark_recovery="later")).strategy
    attractor, nav = later.attractors(pos, np.array([last]))
    assert nav[0] == last and np.isnan(attractor[0]).all()
