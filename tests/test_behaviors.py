"""Direction and magnitude of each basic behaviour on hand-made two- and three-robot cases;
the behaviour registry and the weighted sum; the layout of behaviors.py."""

import ast
import inspect
import math
import pathlib
import re
from types import SimpleNamespace

import numpy as np
import pytest

import behaviors as b
import config
import kernels
from controllers import Sensed
from obstacles import ObstacleSet
from registry import Registry

R = 0.105
AVOID = 0.5
SENSE = 3.5


def nb_of(points):
    return b.neighbourhood(np.asarray(points, dtype=float), SENSE, AVOID)


def test_neighbourhood_masks_and_nearest():
    nb = nb_of([[0, 0], [3.0, 0], [10, 0], [0, 0.4]])
    assert nb.neighbours[0].tolist() == [0, 1, 0, 1]     # (10, 0) is out of range, self excluded
    assert nb.close[0].tolist() == [False, False, False, True]
    assert nb.nearest.tolist() == [3, 0, 1, 0]
    assert nb.count.tolist() == [2, 2, 0, 2]


def test_aggregation_points_to_neighbour_centroid_at_unit_length():
    nb = nb_of([[0, 0], [2, 0], [2, 1], [9, 9]])
    v = b.aggregation_velocity(nb, AVOID)
    expected = np.array([2.0, 0.5]) / np.hypot(2.0, 0.5)
    np.testing.assert_allclose(v[0], expected)
    assert np.linalg.norm(v[3]) == 0.0                   # alone: no pull


def test_aggregation_fades_inside_avoidance_distance():
    nb = nb_of([[0, 0], [0.3, 0]])
    v = b.aggregation_velocity(nb, AVOID)
    np.testing.assert_allclose(v[0], [0.3 / AVOID, 0.0])
    np.testing.assert_allclose(v[1], [-0.3 / AVOID, 0.0])


def test_dispersion_pushes_apart_with_linear_strength():
    nb = nb_of([[0, 0], [0.3, 0], [5, 5]])
    v = b.dispersion_velocity(nb, R, AVOID)
    strength = (AVOID - 0.3) / (AVOID - 2 * R)
    np.testing.assert_allclose(v[0], [-strength, 0.0])
    np.testing.assert_allclose(v[1], [strength, 0.0])
    np.testing.assert_allclose(v[2], [0.0, 0.0])         # nobody close


def test_dispersion_is_one_at_contact_and_zero_at_avoidance_distance():
    contact = b.dispersion_velocity(nb_of([[0, 0], [2 * R, 0]]), R, AVOID)
    np.testing.assert_allclose(contact[0], [-1.0, 0.0])
    edge = b.dispersion_velocity(nb_of([[0, 0], [AVOID, 0]]), R, AVOID)
    np.testing.assert_allclose(edge, 0.0)


def test_dispersion_sums_pushes_from_both_sides():
    nb = nb_of([[0, 0], [0.3, 0], [-0.3, 0]])
    v = b.dispersion_velocity(nb, R, AVOID)
    np.testing.assert_allclose(v[0], [0.0, 0.0], atol=1e-12)   # balanced in the middle


def test_following_matches_mean_neighbour_velocity():
    nb = nb_of([[0, 0], [1, 0], [0, 1]])
    vel = np.array([[0.0, 0.0], [0.22, 0.0], [0.0, 0.22]])
    v = b.following_velocity(nb, vel, 0.22)
    np.testing.assert_allclose(v[0], [0.5, 0.5])
    np.testing.assert_allclose(v[1], [0.0, 0.5])


def test_homing_unit_vector_and_nan_means_no_attractor():
    pos = np.array([[0.0, 0.0], [1.0, 1.0]])
    attractor = np.array([[3.0, 4.0], [np.nan, np.nan]])
    v = b.homing_velocity(pos, attractor)
    np.testing.assert_allclose(v[0], [0.6, 0.8])
    np.testing.assert_allclose(v[1], [0.0, 0.0])


def test_safe_wandering_pushes_off_walls_and_obstacles():
    arena = (0.0, 10.0, 0.0, 10.0)
    obstacles = ObstacleSet.from_vertices([[(4, 4), (6, 4), (6, 6), (4, 6)]])
    pos = np.array([[0.3, 2.0], [5.0, 6.3], [8.0, 8.0]])
    nb = nb_of(pos)
    env = b.surroundings(pos, obstacles, arena)
    v = b.safe_wandering_velocity(nb, env, R, AVOID, np.random.default_rng(0))
    assert v[0, 0] > 0 and abs(v[0, 1]) < 1e-12        # off the left wall, nothing else
    assert v[1, 1] > 0 and abs(v[1, 0]) < 1e-12        # up, away from the obstacle's top
    np.testing.assert_allclose(v[2], 0.0)              # free space: no push, no escape


def test_safe_wandering_escape_never_closes_the_gap():
    # Two robots 0.25 m apart (gap 0.04 m): a possible collision.
    pos = np.array([[5.0, 5.0], [5.25, 5.0]])
    nb = nb_of(pos)
    env = b.surroundings(pos, ObstacleSet.from_vertices([]), (0, 10, 0, 10))
    rng = np.random.default_rng(1)
    dots = []
    for _ in range(500):
        v = b.safe_wandering_velocity(nb, env, R, AVOID, rng)
        dots.append(v[0, 0])          # robot 0's away direction is -x
        assert v[1, 0] >= -1e-12      # robot 1's away direction is +x
        np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0)
    assert max(dots) <= 1e-12
    # The escape direction is random, not fixed.
    assert np.std(dots) > 0.1


def test_flocking_velocity_respects_each_robots_speed():
    cfg = config.default_config()
    rng = np.random.default_rng(3)
    pos = rng.uniform(1, 9, size=(40, 2))
    pos = pos[np.min(np.where(np.eye(40, dtype=bool), 9, np.linalg.norm(
        pos[:, None] - pos[None], axis=2)), axis=1) > 0.21]
    n = len(pos)
    nb = b.neighbourhood(pos, cfg.sensing_range, cfg.avoidance_distance)
    env = b.surroundings(pos, ObstacleSet.from_vertices(cfg.obstacles), cfg.arena)
    speeds = rng.uniform(0.05, 0.22, n)
    vel = rng.normal(size=(n, 2)) * 0.1
    attractor = np.tile(cfg.target, (n, 1))
    v = b.flocking_velocity(vel, attractor, speeds, nb, env, cfg, rng)
    assert np.all(np.linalg.norm(v, axis=1) <= speeds * (1 + 1e-12))
    assert np.all(np.isfinite(v))


def test_slide_removes_the_component_into_a_near_wall():
    pos = np.array([[0.3, 5.0]])
    env = b.surroundings(pos, ObstacleSet.from_vertices([]), (0, 10, 0, 10))
    total = np.array([[-1.0, 0.5]])                     # into the left wall and up
    out = b.slide_along_boundary(total, env, AVOID)
    assert out[0, 0] == pytest.approx(0.0)
    assert out[0, 1] > 0                                 # keeps going along the wall
    head_on = b.slide_along_boundary(np.array([[-1.0, 0.0]]), env, AVOID)
    assert head_on[0, 0] == pytest.approx(0.0) and abs(head_on[0, 1]) == pytest.approx(1.0)


def test_a_weak_drive_along_a_boundary_does_not_turn_a_sliding_robot_back():
    """Pushed nearly head-on into the left wall (drive along it under a quarter of the
    total), a robot that was going down keeps going down; a strong drive, or a robot
    going the same way, decides as before; without a velocity nothing changes."""
    pos = np.array([[0.3, 5.0]] * 4)
    env = b.surroundings(pos, ObstacleSet.from_vertices([]), (0, 10, 0, 10))
    total = np.array([[-1.0, 0.1], [-1.0, 0.1], [-1.0, 0.5], [-1.0, 0.0]])
    vel = np.array([[0.0, -0.2], [0.0, 0.2], [0.0, -0.2], [0.0, 0.2]])
    out = b.slide_along_boundary(total, env, AVOID, vel)
    # The threshold is a quarter of the total's length: drives of 0.24 and 0.26 of it.
    for share, kept in ((0.24, True), (0.26, False)):
        along = share / math.sqrt(1.0 - share * share)          # |(along)| / |total| = share
        edge = b.slide_along_boundary(np.array([[-1.0, along]] * 4), env, AVOID,
                                      np.array([[0.0, -0.2]] * 4))
        assert (edge[0, 1] < 0) == kept, share
    np.testing.assert_allclose(out[:, 0], 0.0, atol=1e-15)
    assert out[0, 1] < 0                 # weak drive up, was going down: keeps going down
    assert out[1, 1] > 0                 # weak drive up, was going up: up
    assert out[2, 1] > 0                 # strong drive up (0.5 of 1.1): turns up
    assert out[3, 1] > 0                 # head-on, was going up: up (not the quarter turn, -y)
    np.testing.assert_allclose(np.abs(out[:, 1]), np.minimum(np.linalg.norm(total, axis=1), 1))
    assert b.slide_along_boundary(total, env, AVOID)[0, 1] > 0   # no velocity: the drive


def test_a_lone_robot_goes_round_an_obstacle_between_it_and_its_landmark():
    """The default route's leg from (8.4, 6.9) to (8.2, 4.4) crosses obstacle O3. A lone
    robot homing straight at it used to stop for good 0.5 m above O3's top edge, at the
    foot of the perpendicular from the landmark, sliding back and forth across it (the
    two slide directions meet there). Its own momentum now carries it round the corner."""
    import flocking_sim
    cfg = config.load_config(overrides={"robots": 1, "max_time": 120.0})
    for seed in (0, 1):
        summary = flocking_sim.run(cfg, seed=seed, record=False).summary
        assert summary["success"], summary
        assert summary["violations"] == 0


def test_behaviours_permute_with_the_robots():
    cfg = config.default_config()
    rng = np.random.default_rng(5)
    pos = np.array([[1.0, 1.0], [1.4, 1.1], [2.0, 3.0], [1.2, 1.6], [6.0, 9.0]])
    vel = rng.normal(size=(5, 2)) * 0.1
    perm = np.array([3, 0, 4, 1, 2])
    for fn in (lambda nb, v: b.aggregation_velocity(nb, AVOID),
               lambda nb, v: b.dispersion_velocity(nb, R, AVOID),
               lambda nb, v: b.following_velocity(nb, v, 0.22)):
        a = fn(b.neighbourhood(pos, SENSE, AVOID), vel)
        p = fn(b.neighbourhood(pos[perm], SENSE, AVOID), vel[perm])
        np.testing.assert_allclose(p, a[perm], atol=1e-12)
    del cfg


def test_neighbourhood_distances_are_pdist_with_inf_on_the_diagonal():
    from scipy.spatial.distance import pdist, squareform
    pos = np.random.default_rng(3).random((9, 2)) * 4
    nb = b.neighbourhood(pos, SENSE, AVOID)
    expected = squareform(pdist(pos))
    off = ~np.eye(9, dtype=bool)
    assert np.array_equal(nb.dist[off], expected[off])
    assert np.all(np.isinf(np.diag(nb.dist)))
    # The same with the condensed distances passed in, and for one robot.
    again = b.neighbourhood(pos, SENSE, AVOID, pair_dist=pdist(pos))
    assert np.array_equal(again.dist, nb.dist) and np.array_equal(again.nearest, nb.nearest)
    alone = b.neighbourhood(pos[:1], SENSE, AVOID)
    assert alone.count.tolist() == [0] and alone.neighbours.tolist() == [[0.0]]


def test_a_batch_neighbourhood_from_squares_has_the_distance_masks():
    """Masks from squared distances (exact thresholds) are the distance masks, also for
    pairs exactly at the sensing range and the avoidance distance."""
    pos = np.array([[[0.0, 0.0], [SENSE, 0.0], [0.0, AVOID], [0.1, 0.2], [SENSE, 0.3]]])
    n = pos.shape[1]
    eye = np.arange(n)
    dist = b.pair_distances(pos)
    dist[:, eye, eye] = np.inf
    squares = b.pair_squares(pos)
    squares[:, eye, eye] = np.inf
    plain = b.neighbourhood(pos, SENSE, AVOID, dist.copy(), diagonal_masked=True,
                            buffers=b.DenseBuffers(1, n))
    sq = b.neighbourhood(pos, SENSE, AVOID, squares, diagonal_masked=True,
                         buffers=b.DenseBuffers(1, n), squared=True)
    assert plain.neighbours[0, 0, 1] == 1.0 and plain.close[0, 0, 2] == False  # noqa: E712
    assert np.array_equal(plain.neighbours, sq.neighbours)
    assert np.array_equal(plain.close, sq.close)
    assert np.array_equal(plain.nearest, sq.nearest)
    assert np.array_equal(plain.dist_to(plain.nearest), sq.dist_to(sq.nearest))
    assert np.array_equal(plain.close_push(R, AVOID), sq.close_push(R, AVOID))
    with pytest.raises(ValueError, match="squared"):
        b.neighbourhood(pos[0], SENSE, AVOID, squares[0], squared=True)


def _walls_env(pos):
    walls = np.concatenate([pos, 10.0 - pos], axis=-1)[..., [0, 2, 1, 3]]
    return b.Surroundings(walls, np.full(pos.shape[:-1], np.inf), np.zeros(pos.shape),
                          walls.min(axis=-1),
                          np.take(b.WALL_NORMALS, walls.argmin(axis=-1), axis=0))


def test_escapes_on_a_last_bit_tie_are_the_single_runs():
    """Robot 2's square is smaller than robot 1's but both round to the same distance;
    a batch from squared distances names robot 1 as the single run does, so the escape
    directions, which use the index, are the single run's to the bit."""
    x, e = 0.29, 3e-9
    pos = np.array([[5.0, 5.0], [5.0 + x, 5.0 + e], [5.0 + x, 5.0], [9.0, 9.0]])
    n = len(pos)
    squares = b.pair_squares(pos[None])
    squares[:, np.arange(n), np.arange(n)] = np.inf
    nearest, _ = b.nearest_by_squares(squares)
    single = b.neighbourhood(pos, SENSE, AVOID)
    assert single.nearest[0] == 1 and np.array_equal(nearest[0], single.nearest)
    batch = b.neighbourhood(pos[None], SENSE, AVOID, squares, diagonal_masked=True,
                            nearest=nearest, buffers=b.DenseBuffers(1, n), squared=True)
    assert np.array_equal(batch.dist_to(batch.nearest)[0], single.dist_to(single.nearest))
    env, env_b = _walls_env(pos), _walls_env(pos[None])
    for seed in range(20):         # escapes that robot 1 and robot 2 would reflect apart
        for by_rows in (10 ** 9, 0):
            one = b.safe_wandering_velocity(single, env, R, AVOID,
                                            np.random.default_rng(seed), by_rows=by_rows)
            many = b.safe_wandering_velocity(batch, env_b, R, AVOID,
                                             [np.random.default_rng(seed)], by_rows=by_rows)
            assert np.array_equal(one, many[0])


def test_escapes_by_rows_equal_the_dense_escapes():
    """From ``by_rows`` robots the random escapes are computed only for the robots in
    danger; that gives bitwise the dense computation of each single run."""
    rng = np.random.default_rng(4)
    B, n = 3, 60
    pos = rng.uniform(0.2, 3.0, size=(B, n, 2))                 # crowded: some in danger

    def single(k, by_rows):
        nb = b.neighbourhood(pos[k], SENSE, AVOID)
        danger = nb.dist_to(nb.nearest) - 2 * R < 0.5 * (AVOID - 2 * R)
        assert danger.any() and not danger.all()               # both kinds of rows
        return b.safe_wandering_velocity(nb, _walls_env(pos[k]), R, AVOID,
                                         np.random.default_rng(k), by_rows=by_rows)

    dense = np.stack([single(k, 10 ** 9) for k in range(B)])
    rows = np.stack([single(k, 0) for k in range(B)])
    assert np.array_equal(dense, rows)
    # A batch, from squared distances or from distances, either way.
    squares = b.pair_squares(pos)
    squares[:, np.arange(n), np.arange(n)] = np.inf
    dist = np.sqrt(squares)
    for by_rows in (10 ** 9, 0):
        for d, squared in ((squares, True), (dist, False)):
            nb = b.neighbourhood(pos, SENSE, AVOID, d.copy(), diagonal_masked=True,
                                 buffers=b.DenseBuffers(B, n), squared=squared)
            got = b.safe_wandering_velocity(nb, _walls_env(pos), R, AVOID,
                                            [np.random.default_rng(k) for k in range(B)],
                                            by_rows=by_rows)
            assert np.array_equal(got, dense)
    # The default switches at BY_ROWS robots in all: below it, the dense path.
    assert b.BY_ROWS > B * n


def test_slides_by_rows_equal_the_dense_slides():
    """From ``by_rows`` robots only the rows near a boundary are slid; bitwise the same,
    including head-on pushes (the quarter turn) and the input left unchanged."""
    rng = np.random.default_rng(8)
    pos = rng.uniform(0.0, 10.0, size=(4, 50, 2))
    pos[0, :5] = [[0.2, 1.0 + k] for k in range(5)]            # near the left wall
    env = _walls_env(pos)
    total = rng.normal(size=pos.shape)
    total[0, :5] = -env.boundary_normal[0, :5] * 0.7          # straight into the wall
    before = total.copy()
    results = [b.slide_along_boundary(total, env, AVOID, by_rows=by_rows)
               for by_rows in (10 ** 9, 0)]
    assert np.array_equal(results[0], results[1])
    assert np.array_equal(results[0], b.slide_along_boundary(total, env, AVOID))
    assert np.array_equal(total, before)
    near = env.boundary_dist < AVOID
    assert near.any() and not near.all()
    assert not np.array_equal(results[0], total)
    # Head-on: turned a quarter clockwise from the normal (1, 0), length kept.
    assert np.allclose(results[0][0, :5], [[0.0, -0.7]] * 5)
    # With velocities: robots 0-2 were going up (+y), against the quarter turn; the
    # weak-drive rule keeps them going up, in both paths, with the same bits.
    vel = rng.normal(size=pos.shape) * 0.2
    vel[0, :3] = [0.0, 0.2]
    with_vel = [b.slide_along_boundary(total, env, AVOID, vel, by_rows=by_rows)
                for by_rows in (10 ** 9, 0)]
    assert np.array_equal(with_vel[0], with_vel[1])
    assert np.allclose(with_vel[0][0, :3], [[0.0, 0.7]] * 3)
    assert not np.array_equal(with_vel[0], results[0])


# --------------------------------------------------------------------------------------
# The registry and the weighted sum
# --------------------------------------------------------------------------------------
def _scene(n=30, seed=3):
    cfg = config.default_config()
    rng = np.random.default_rng(seed)
    pos = rng.uniform(1, 9, size=(4 * n, 2))
    keep = [0]
    for i in range(1, len(pos)):            # robots at least 0.21 m apart
        if len(keep) < n and np.min(np.linalg.norm(pos[keep] - pos[i], axis=1)) > 0.21:
            keep.append(i)
    pos = pos[keep]
    nb = b.neighbourhood(pos, cfg.sensing_range, cfg.avoidance_distance)
    env = b.surroundings(pos, ObstacleSet.from_vertices(cfg.obstacles), cfg.arena)
    vel = rng.normal(size=pos.shape) * 0.1
    attractor = np.tile(cfg.target, (len(pos), 1))
    attractor[::4] = np.nan                                     # some without one
    speeds = rng.uniform(0.05, 0.22, len(pos))
    return cfg, Sensed(pos, vel, speeds, attractor, nb, env)


def test_the_built_in_behaviours_are_registered_in_the_order_of_summation_with_their_weights():
    built_in = [e for e in b.BEHAVIOURS.entries() if e.meta["plugin"] is None]  # not plugins'
    assert tuple(e.name for e in built_in) == ("homing", "aggregation", "dispersion",
                                               "following", "safe_wandering", "wandering")
    cfg = config.default_config()
    for entry in built_in:
        assert entry.meta["weight"] == getattr(config, f"WEIGHT_{entry.name.upper()}")
        assert b.weight(cfg, entry.name) == getattr(cfg, f"weight_{entry.name}")
        assert entry.help and callable(entry.obj)


def test_registered_behaviours_are_the_velocity_functions_on_what_robots_sense():
    cfg, s = _scene()
    expected = {
        "homing": b.homing_velocity(s.pos, s.attractor),
        "aggregation": b.aggregation_velocity(s.nb, cfg.avoidance_distance),
        "dispersion": b.dispersion_velocity(s.nb, cfg.radius, cfg.avoidance_distance),
        "following": b.following_velocity(s.nb, s.vel, cfg.max_speed),
        "safe_wandering": b.safe_wandering_velocity(s.nb, s.env, cfg.radius,
                                                    cfg.avoidance_distance,
                                                    np.random.default_rng(9)),
        "wandering": b.wandering_velocity(s.nb, s.vel, s.attractor,
                                          cfg.wander_drift * cfg.dt, np.random.default_rng(9)),
    }
    for entry in [e for e in b.BEHAVIOURS.entries() if e.meta["plugin"] is None]:
        rng = np.random.default_rng(9)
        got = entry.obj(s, cfg, rng)
        assert got.shape == s.pos.shape and np.array_equal(got, expected[entry.name])


def test_flocking_is_the_weighted_sum_over_the_registry():
    cfg, s = _scene()
    default = b.flocking(s, cfg, np.random.default_rng(1))
    assert np.array_equal(default, b.flocking_velocity(s.vel, s.attractor, s.speeds, s.nb,
                                                       s.env, cfg, np.random.default_rng(1)))
    # The same entries in a registry of one's own: the same bits.
    mine = Registry("behaviour")
    for e in b.BEHAVIOURS.entries():
        mine.add(e.name, e.obj, e.help, **e.meta)
    assert np.array_equal(b.flocking(s, cfg, np.random.default_rng(1), mine), default)
    # A sixth behaviour adds its weighted term; one of weight 0 changes nothing.
    mine.add("still", lambda sensed, cfg, rng: np.ones(sensed.pos.shape), "adds (1, 1)",
             weight=0.0)
    assert np.array_equal(b.flocking(s, cfg, np.random.default_rng(1), mine), default)
    assert np.linalg.norm(default, axis=1).max() <= s.speeds.max() * (1 + 1e-12)


def test_a_behaviour_alone_is_weighted_clipped_and_scaled_to_each_speed():
    pos = np.array([[5.0, 5.0], [2.0, 8.0]])                   # far from walls and apart
    nb = b.neighbourhood(pos, 0.5, AVOID)
    env = b.surroundings(pos, ObstacleSet.from_vertices([]), (0, 10, 0, 10))
    sensed = Sensed(pos, np.zeros((2, 2)), np.array([0.2, 0.1]), pos, nb, env)
    east = Registry("behaviour")
    east.add("east", lambda sensed, cfg, rng: np.tile([1.0, 0.0], (len(sensed.pos), 1)),
             "due east", weight=0.5)
    cfg = SimpleNamespace(avoidance_distance=AVOID)             # no weight_east: the default
    assert b.weight(cfg, "east", east) == 0.5
    assert np.array_equal(b.flocking(sensed, cfg, None, east), [[0.1, 0.0], [0.05, 0.0]])
    cfg = SimpleNamespace(avoidance_distance=AVOID, weight_east=4.0)      # clipped to 1
    assert b.weight(cfg, "east", east) == 4.0
    assert np.array_equal(b.flocking(sensed, cfg, None, east), [[0.2, 0.0], [0.1, 0.0]])
    assert np.array_equal(b.flocking(sensed, cfg, None, Registry("behaviour")), np.zeros((2, 2)))


# --------------------------------------------------------------------------------------
# The module reads like the paper
# --------------------------------------------------------------------------------------
def test_behaviors_opens_with_the_interface_then_the_behaviours_then_the_sum():
    line = {name: inspect.getsourcelines(getattr(b, name))[1] for name in (
        "NeighbourhoodProtocol", "Surroundings", "homing_velocity", "safe_wandering_velocity",
        "flocking", "Neighbourhood", "neighbourhood", "SparseNeighbourhood", "surroundings")}
    tree = ast.parse(pathlib.Path(b.__file__).read_text())
    first = next(node for node in tree.body if isinstance(node, (ast.ClassDef, ast.FunctionDef)))
    assert first.name == "NeighbourhoodProtocol"
    assert (line["NeighbourhoodProtocol"] < line["Surroundings"] < line["homing_velocity"]
            < line["safe_wandering_velocity"] < line["flocking"] < line["Neighbourhood"])
    assert min(line["neighbourhood"], line["SparseNeighbourhood"], line["surroundings"]) \
        > line["flocking"]
    # Both neighbourhoods offer everything the interface names.
    wanted = [n for n in vars(b.NeighbourhoodProtocol) if not n.startswith("_")]
    wanted += list(b.NeighbourhoodProtocol.__annotations__)
    for cls in (b.Neighbourhood, b.SparseNeighbourhood):
        missing = [n for n in wanted if not hasattr(cls, n)
                   and n not in cls.__dataclass_fields__]
        assert missing == [], (cls, missing)


# Numbers with time units, speed ratios, percentages, dates: measurement history.
_HISTORY = re.compile(r"\d\s*(%|us\b|µs|ms\b)|times as (fast|slow)|side by side|"
                      r"\(measured\)|\b(19|20)\d\d\b|faster than|slower than", re.I)


@pytest.mark.parametrize("module", [b, kernels])
def test_comments_and_docstrings_carry_no_timings_or_dates(module):
    source = pathlib.Path(module.__file__).read_text()
    hits = [line.strip() for line in source.splitlines() if _HISTORY.search(line)]
    assert hits == []


@pytest.mark.parametrize("module", [b, kernels])
def test_every_public_function_and_method_has_a_docstring(module):
    missing = []
    for name, obj in vars(module).items():
        if name.startswith("_") or getattr(obj, "__module__", None) != module.__name__:
            continue
        if inspect.isfunction(obj) and not obj.__doc__:
            missing.append(name)
        if inspect.isclass(obj):
            missing += [f"{name}.{m}" for m, f in vars(obj).items()
                        if inspect.isfunction(f) and not m.startswith("_") and not f.__doc__]
    assert missing == []
