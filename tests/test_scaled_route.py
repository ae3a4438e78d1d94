"""The grown default scenario (config.scaled_overrides) is the same task at any size:
route points and legs clear of the grown obstacles, landmarks within sensing range of
each other, the start as dense as the default's, and the default strategy completes it."""

import math
import os

import numpy as np
import pytest

import config
import flocking_sim as fs
import navigation
from obstacles import ObstacleSet

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

SIZES = [1, 13, 30, 31, 50, 100, 300, 1000, 10_000, 100_000]


def grown(robots):
    cfg = config.load_config(overrides=config.scaled_overrides(robots))
    return cfg, ObstacleSet.from_vertices(cfg.obstacles)


def points_of(cfg):
    """The route with the target, its last point: (m, 2) metres."""
    return np.array(list(cfg.route) + [cfg.target])


@pytest.mark.parametrize("robots", SIZES)
def test_every_route_point_is_clear_by_radius_and_avoidance_distance(robots):
    cfg, obstacles = grown(robots)
    clear = navigation.clearance_at(points_of(cfg), obstacles, cfg.arena)
    assert clear.min() >= cfg.radius + cfg.avoidance_distance


@pytest.mark.parametrize("robots", SIZES)
def test_every_leg_is_a_clear_line_within_sensing_range(robots):
    cfg, obstacles = grown(robots)
    points = points_of(cfg)
    gaps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    assert gaps.max() <= 0.85 * cfg.sensing_range + 1e-9
    for a, b in zip(points[:-1], points[1:]):
        assert navigation.segments_clear(a, b[None, :], obstacles, cfg.arena,
                                         cfg.radius + cfg.avoidance_distance, 0.05)[0], (a, b)


@pytest.mark.parametrize("robots", SIZES)
def test_the_route_passes_the_grown_landmarks_in_order(robots):
    """The same route: each of config.ROUTE's landmarks outside the start region, grown,
    is one of the route's points (or, where it lacks the clearance, a point within two
    grid cells of it), in the same order, and the route ends at the grown target."""
    cfg, _ = grown(robots)
    k = (cfg.arena[1] - cfg.arena[0]) / (config.ARENA[1] - config.ARENA[0])
    points = points_of(cfg)
    cell = (cfg.arena[1] - cfg.arena[0]) / 100
    x0, x1, y0, y1 = config.START_REGION
    at = -1
    for x, y in config.ROUTE:
        if x0 <= x <= x1 and y0 <= y <= y1:
            continue
        d = np.linalg.norm(points - (x * k, y * k), axis=1)
        i = int(np.argmin(d))
        assert d[i] <= 2 * math.sqrt(2) * cell and i > at
        at = i
    np.testing.assert_allclose(points[-1], np.array(config.TARGET) * k)


@pytest.mark.parametrize("robots", SIZES)
def test_every_start_position_senses_a_landmark(robots):
    """As in the default scenario, where the whole start region is within sensing range
    of the first landmark: a robot that senses no landmark and no moving robot stays
    where it starts (653 of 1,000 did before the start region was swept)."""
    cfg, _ = grown(robots)
    assert len(navigation.uncovered(points_of(cfg), cfg.start_region, cfg.sensing_range)) == 0


def test_up_to_the_default_population_the_route_keeps_its_first_landmark():
    for robots in (1, 30):
        cfg, _ = grown(robots)
        assert cfg.route[0] == config.ROUTE[0]


def test_the_straight_subdivision_of_the_grown_route_enters_an_obstacle():
    """Why the legs are planned: the leg from the fourth landmark to the fifth crosses
    O3 (as in the default scenario, where the flock slides round O3), and subdivided
    straight at the grown size its points lie inside O3."""
    for robots, inside in ((100, 1), (1000, 2), (10_000, 8)):
        cfg, obstacles = grown(robots)
        k = (cfg.arena[1] - cfg.arena[0]) / (config.ARENA[1] - config.ARENA[0])
        straight = navigation.subdivide(np.array(list(config.ROUTE) + [config.TARGET]) * k,
                                        0.85 * cfg.sensing_range)
        assert (navigation.clearance_at(straight, obstacles, cfg.arena) < 0).sum() == inside
    default = config.default_config()
    leg = navigation.segments_clear(np.array(default.route[3]), np.array([default.route[4]]),
                                    ObstacleSet.from_vertices(default.obstacles),
                                    default.arena, 0.0, 0.01)
    assert not leg[0]


def quarter_start():
    """The default task from the upper-left quarter, the start the grown task grows."""
    return config.load_config(os.path.join(ROOT, "experiments", "scenarios",
                                           "quarter_start.toml"))


@pytest.mark.parametrize("robots", [100, 300, 1000, 10_000])
def test_the_start_is_as_dense_as_the_default_and_the_rest_grows_with_it(robots):
    cfg, _ = grown(robots)
    default = quarter_start()
    sx0, sx1, sy0, sy1 = cfg.start_region
    dx0, dx1, dy0, dy1 = default.start_region
    density = robots / ((sx1 - sx0) * (sy1 - sy0))
    assert density == pytest.approx(default.robots / ((dx1 - dx0) * (dy1 - dy0)))
    k = math.sqrt(robots / default.robots)
    assert cfg.arena[1] - cfg.arena[0] == pytest.approx(10 * k)
    assert cfg.target_tolerance == pytest.approx(default.target_tolerance * k)
    assert cfg.target_region_radius == pytest.approx(default.target_region_radius * k)
    assert cfg.max_time == pytest.approx(default.max_time * k)


def test_the_grown_scenario_is_the_default_up_to_the_default_population():
    default = quarter_start()
    for robots in (1, 30):
        cfg, _ = grown(robots)
        assert (cfg.arena, cfg.start_region, cfg.target, cfg.obstacles, cfg.max_time,
                cfg.target_tolerance) == (default.arena, default.start_region, default.target,
                                          default.obstacles, default.max_time,
                                          default.target_tolerance)


def test_the_default_strategy_completes_the_grown_task():
    """A full run of 50 robots: the route is grown, and its straight subdivision would
    enter O3, as at 100 robots and more (experiments/statistical_checks.py runs 100 and
    300 robots too)."""
    assert_grown_task_completes(50, within=200.0)          # measured 86.5 s


def assert_grown_task_completes(robots, within):
    """The centroid reaches the target well before the cap (``within`` [s]), every robot
    leaves the start, nothing collides. Returns the run's summary."""
    cfg, _ = grown(robots)
    assert cfg.strategy == "reactive" and cfg.completion == "centroid"
    result = fs.run(cfg, record=True, record_every=1000)
    summary = result.summary
    assert summary["success"], summary
    assert summary["time_to_target_s"] < within
    assert summary["violations"] == 0
    positions = result.trajectory["positions"]
    moved = np.linalg.norm(positions[-1] - positions[0], axis=1)
    assert moved.min() > 0.5 * np.linalg.norm(np.subtract(cfg.target, cfg.route[0]))
    return summary
