"""Direction and magnitude of each basic behaviour on hand-made two- and three-robot cases."""

import math

import numpy as np
import pytest

import behaviors as b
import config
from obstacles import ObstacleSet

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


def test_pdist_fast_path_gives_scipys_bits():
    from scipy.spatial.distance import pdist as scipy_pdist

    rng = np.random.default_rng(11)
    for n in (2, 3, 17, 150):
        pos = rng.uniform(-50, 50, size=(n, 2))
        assert np.array_equal(b.pdist(pos), scipy_pdist(pos))
    strided = rng.uniform(0, 10, size=(20, 4))[:, ::2]     # not contiguous: scipy's path
    assert np.array_equal(b.pdist(strided), scipy_pdist(strided))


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


def test_gathers_match_fancy_indexing_for_one_run_and_a_batch():
    rng = np.random.default_rng(0)
    for shape in [(7,), (4, 7)]:
        a = rng.random(shape + (5,))
        vectors = rng.random(shape + (2,))
        index = rng.integers(0, 5, shape)
        rows = rng.integers(0, 7, shape)
        lead = np.indices(shape)
        assert np.array_equal(b._entries_at(a, index), a[(*lead, index)])
        assert np.array_equal(b._rows_at(vectors, rows), vectors[(*lead[:-1], rows)])


def test_unit_clip_and_mean_helpers():
    v = np.array([[3.0, 4.0], [0.0, 0.0], [-0.0, 0.0], [1e-300, 0.0], [0.3, -0.1]])
    u = b._unit(v)
    assert np.allclose(b.norms(u[[0, 3, 4]]), 1.0)
    assert np.array_equal(np.abs(u[1:3]), np.zeros((2, 2)))
    assert np.array_equal(u[0], [0.6, 0.8])
    clipped = b._clip_norm(v * 2.0, 1.0)
    assert np.all(b.norms(clipped) <= 1.0 + 1e-15)
    assert np.array_equal(clipped[4], v[4] * 2.0)          # shorter than 1: unchanged, bitwise
    assert np.array_equal(b.norms(v), np.linalg.norm(v, axis=-1))
    total = np.array([[2.0, 4.0], [0.0, 0.0]])
    assert np.array_equal(b._mean(total, np.array([[2.0], [0.0]])), [[1.0, 2.0], [0.0, 0.0]])


@pytest.mark.parametrize("n", [3, 16, 70])
def test_batched_distances_are_bitwise_pdist(n):
    """Both ways of forming differences (broadcast below 16 robots, a matrix product
    from 16) give exactly scipy's pdist distances."""
    from scipy.spatial.distance import pdist, squareform
    rng = np.random.default_rng(n)
    pos = rng.random((4, n, 2)) * rng.choice([1e-3, 1.0, 1e3], size=(4, n, 2))
    dist = b.pair_distances(pos)
    for k in range(4):
        assert np.array_equal(dist[k], squareform(pdist(pos[k])))
    x = pos[..., 0]
    assert np.array_equal(b._differences(x, np.empty((4, n, n))), x[..., :, None] - x[..., None, :])


def test_square_thresholds_decide_exactly_as_the_square_root():
    """s <= square_threshold(r) exactly when sqrt(s) <= r (and < r when strict),
    checked at the threshold and the doubles next to it."""
    rng = np.random.default_rng(5)
    for r in [3.5, 0.5, 0.21, 1.0, 2.0, 1e-3, 123.456, *rng.uniform(0.01, 50, 20)]:
        for strict in (False, True):
            s = b.square_threshold(r, strict)
            inside = (lambda v: math.sqrt(v) < r) if strict else (lambda v: math.sqrt(v) <= r)
            assert inside(s) and not inside(math.nextafter(s, math.inf))
    assert b.square_threshold(0.0) == 0.0 and b.square_threshold(0.0, True) < 0
    with pytest.raises(ValueError, match="NaN"):
        b.square_threshold(math.nan)
    # The masks of a batch neighbourhood from squared distances are the distance masks,
    # also for pairs exactly at the sensing range and the avoidance distance.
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


def test_nearest_by_squares_and_escapes_on_a_tie_to_the_last_bit():
    """Robot 2's square is smaller than robot 1's but both round to the same distance:
    argmin over the squares names robot 2, argmin over the distances (the single run)
    robot 1, and so does nearest_by_squares; the escape direction, which uses the
    index, is the single run's to the bit."""
    x, e = 0.29, 3e-9
    pos = np.array([[5.0, 5.0], [5.0 + x, 5.0 + e], [5.0 + x, 5.0], [9.0, 9.0]])
    squares = b.pair_squares(pos[None])
    n = len(pos)
    squares[:, np.arange(n), np.arange(n)] = np.inf
    assert squares[0, 0, 1] > squares[0, 0, 2]
    assert math.sqrt(squares[0, 0, 1]) == math.sqrt(squares[0, 0, 2])
    nearest, dist = b.nearest_by_squares(squares)
    single = b.neighbourhood(pos, SENSE, AVOID)
    assert np.argmin(squares, axis=-1)[0, 0] == 2 and single.nearest[0] == 1   # the trap
    assert np.array_equal(nearest[0], single.nearest)
    assert np.array_equal(squares[0, :, :], b.pair_squares(pos[None])[0] + np.diag([np.inf] * n))
    assert np.array_equal(dist[0], single.dist_to(single.nearest))
    batch = b.neighbourhood(pos[None], SENSE, AVOID, squares, diagonal_masked=True,
                            nearest=nearest, buffers=b.DenseBuffers(1, n), squared=True)
    env, env_b = _walls_env(pos), _walls_env(pos[None])
    for seed in range(20):         # escapes that robot 1 and robot 2 would reflect apart
        one = b.safe_wandering_velocity(single, env, R, AVOID, np.random.default_rng(seed))
        many = b.safe_wandering_velocity(batch, env_b, R, AVOID, [np.random.default_rng(seed)])
        assert np.array_equal(one, many[0])
    assert np.array_equal(b._nearest_rows(batch, np.array([0, 1])), single.nearest[:2])
    rng = np.random.default_rng(2)
    for n in (1, 2, 5, 40):
        pos = rng.random((3, n, 2)) * 5
        sq = b.pair_squares(pos)
        sq[:, np.arange(n), np.arange(n)] = np.inf
        nearest, dist = b.nearest_by_squares(sq)
        assert np.array_equal(dist, np.sqrt(sq).min(axis=-1))
        assert np.array_equal(nearest, np.argmin(np.sqrt(sq), axis=-1))
    with pytest.raises(ValueError, match="C-contiguous"):
        b.nearest_by_squares(np.ones((4, 4)).T[:, :3])


def _walls_env(pos):
    walls = np.concatenate([pos, 10.0 - pos], axis=-1)[..., [0, 2, 1, 3]]
    return b.Surroundings(walls, np.full(pos.shape[:-1], np.inf), np.zeros(pos.shape),
                          walls.min(axis=-1),
                          np.take(b.WALL_NORMALS, walls.argmin(axis=-1), axis=0))


def test_escapes_by_rows_equal_the_dense_escapes(monkeypatch):
    """Big populations and squared batches compute the random escapes only for the
    robots in danger; that gives bitwise the dense computation of each single run."""
    rng = np.random.default_rng(4)
    B, n = 3, 60
    pos = rng.uniform(0.2, 3.0, size=(B, n, 2))                 # crowded: some in danger

    def single(k, threshold):
        monkeypatch.setattr(b, "_BY_ROWS", threshold)
        nb = b.neighbourhood(pos[k], SENSE, AVOID)
        danger = nb.dist_to(nb.nearest) - 2 * R < 0.5 * (AVOID - 2 * R)
        assert danger.any() and not danger.all()               # both kinds of rows
        return b.safe_wandering_velocity(nb, _walls_env(pos[k]), R, AVOID,
                                         np.random.default_rng(k))

    dense = np.stack([single(k, 10 ** 9) for k in range(B)])
    rows = np.stack([single(k, 0) for k in range(B)])
    assert np.array_equal(dense, rows)
    # A batch from squared distances always takes the rows; from distances, the dense
    # form below the threshold and the rows above it.
    squares = b.pair_squares(pos)
    squares[:, np.arange(n), np.arange(n)] = np.inf
    dist = np.sqrt(squares)
    for threshold in (10 ** 9, 0):
        monkeypatch.setattr(b, "_BY_ROWS", threshold)
        for d, squared in ((squares, True), (dist, False)):
            nb = b.neighbourhood(pos, SENSE, AVOID, d.copy(), diagonal_masked=True,
                                 buffers=b.DenseBuffers(B, n), squared=squared)
            got = b.safe_wandering_velocity(nb, _walls_env(pos), R, AVOID,
                                            [np.random.default_rng(k) for k in range(B)])
            assert np.array_equal(got, dense)


def test_slides_by_rows_equal_the_dense_slides(monkeypatch):
    """From _BY_ROWS robots only the rows near a boundary are slid; bitwise the same,
    including head-on pushes (the quarter turn) and the input left unchanged."""
    rng = np.random.default_rng(8)
    pos = rng.uniform(0.0, 10.0, size=(4, 50, 2))
    pos[0, :5] = [[0.2, 1.0 + k] for k in range(5)]            # near the left wall
    env = _walls_env(pos)
    total = rng.normal(size=pos.shape)
    total[0, :5] = -env.boundary_normal[0, :5] * 0.7          # straight into the wall
    before = total.copy()
    results = []
    for threshold in (10 ** 9, 0):
        monkeypatch.setattr(b, "_BY_ROWS", threshold)
        results.append(b.slide_along_boundary(total, env, AVOID))
    assert np.array_equal(results[0], results[1])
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
    with_vel = []
    for threshold in (10 ** 9, 0):
        monkeypatch.setattr(b, "_BY_ROWS", threshold)
        with_vel.append(b.slide_along_boundary(total, env, AVOID, vel))
    assert np.array_equal(with_vel[0], with_vel[1])
    assert np.allclose(with_vel[0][0, :3], [[0.0, 0.7]] * 3)
    assert not np.array_equal(with_vel[0], results[0])
