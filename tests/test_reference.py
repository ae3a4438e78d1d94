"""The loop-based reference (tests/reference.py) and the fast paths agree.

Velocities on many random states (populations 1 to 60, with and without
obstacles, robots near walls and obstacles, close pairs, partial neighbourhoods,
every behaviour alone), single runs, batches and, where present, the sparse
(k-d tree) neighbourhood; the safety check on crowded moves; and full steps of
the simulation. np.allclose(rtol=1e-9, atol=1e-12) throughout. No timings.
"""

import math

import numpy as np
import pytest

import behaviors as b
import config
import flocking_sim as fs
import reference as ref  # tests/reference.py, the loop oracle
from obstacles import ObstacleSet

RTOL, ATOL = 1e-9, 1e-12
POPULATIONS = (1, 2, 3, 5, 8, 13, 20, 30, 45, 60)

BASE = config.default_config()
WEIGHTS = ("weight_safe_wandering", "weight_following", "weight_aggregation",
           "weight_dispersion", "weight_homing", "weight_wandering")


def _configs():
    """Scenario variants: (name, cfg). Geometry is only read, never validated, here."""
    out = [("default", BASE),
           ("short-range", BASE.replace(sensing_range=1.0)),
           ("no-obstacles", BASE.replace(obstacles=[])),
           ("waffle", BASE.replace(robot_profile="waffle_pi", avoidance_distance=0.7)),
           ("fast-weights", BASE.replace(weight_aggregation=2.0, weight_following=1.5,
                                         speed_multiplier=0.7))]
    for w in WEIGHTS:                       # each behaviour alone
        out.append((w + "-only", BASE.replace(**{k: (1.0 if k == w else 0.0)
                                                for k in WEIGHTS})))
    return out


CONFIGS = _configs()


def _clearance(points, obstacles, arena):
    xmin, xmax, ymin, ymax = arena
    x, y = points[:, 0], points[:, 1]
    gap = np.minimum(np.minimum(x - xmin, xmax - x), np.minimum(y - ymin, ymax - y))
    if len(obstacles):
        gap = np.minimum(gap, obstacles.clearance(points))
    return gap


def random_state(rng, n, cfg, obstacles):
    """A safe random state: (pos, vel, attractor, speeds).

    Robots are placed one by one, each candidate of one kind: anywhere free, just
    off a wall, just off an obstacle edge, or next to an already placed robot (a
    close pair, from contact to the avoidance distance), kept when it clears
    walls, obstacles (by its radius) and every robot (by 2 radii).
    """
    r, A = cfg.radius, cfg.avoidance_distance
    xmin, xmax, ymin, ymax = cfg.arena
    pos = np.empty((n, 2))
    count, tries = 0, 0
    while count < n:
        tries += 1
        assert tries < 200000, "could not place the robots"
        kind = rng.choice(4, p=[0.4, 0.2, 0.15, 0.25])
        if kind == 1:                                         # just off a wall
            gap = r + rng.uniform(0.0, A)
            wall = rng.integers(4)
            x, y = rng.uniform(xmin + r, xmax - r), rng.uniform(ymin + r, ymax - r)
            x = (xmin + gap, xmax - gap, x, x)[wall]
            y = (y, y, ymin + gap, ymax - gap)[wall]
            c = np.array([x, y])
        elif kind == 2 and len(obstacles):                    # just off an obstacle edge
            e = rng.integers(len(obstacles.seg_a))
            a, bb = obstacles.seg_a[e], obstacles.seg_b[e]
            t = rng.uniform(-0.1, 1.1)
            d = bb - a
            normal = np.array([d[1], -d[0]]) / np.hypot(*d) * rng.choice([-1.0, 1.0])
            c = a + t * d + normal * (r + rng.uniform(0.0, A))
        elif kind == 3 and count:                             # close pair
            angle = rng.uniform(0, 2 * np.pi)
            c = pos[rng.integers(count)] + (2 * r + rng.uniform(0.0, 1.2 * A)) * np.array(
                [np.cos(angle), np.sin(angle)])
        else:
            c = np.array([rng.uniform(xmin + r, xmax - r), rng.uniform(ymin + r, ymax - r)])
        if _clearance(c[None], obstacles, cfg.arena)[0] < r:
            continue
        if count and np.min(np.hypot(*(pos[:count] - c).T)) < 2 * r:
            continue
        pos[count] = c
        count += 1
    heading = rng.uniform(0, 2 * np.pi, n)
    vel = np.column_stack([np.cos(heading), np.sin(heading)]) * rng.uniform(
        0, cfg.max_speed, n)[:, None]
    attractor = np.column_stack([rng.uniform(xmin, xmax, n), rng.uniform(ymin, ymax, n)])
    attractor[rng.random(n) < 0.3] = np.nan
    if n > 2:
        attractor[1] = pos[1]                                 # standing on its attractor
    speeds = rng.uniform(0.5, 1.0, n) * cfg.max_speed
    return pos, vel, attractor, speeds


def fast_velocity(pos, vel, attractor, speeds, obstacles, cfg, rng):
    nb = b.neighbourhood(pos, cfg.sensing_range, cfg.avoidance_distance)
    env = b.surroundings(pos, obstacles, cfg.arena)
    return b.flocking_velocity(vel, attractor, speeds, nb, env, cfg, rng)


def _cases():
    for name, cfg in CONFIGS:
        for n in POPULATIONS:
            yield pytest.param(name, cfg, n, id=f"{name}-{n}")


@pytest.mark.parametrize("name, cfg, n", list(_cases()))
def test_velocities_agree_on_random_states(name, cfg, n):
    obstacles = ObstacleSet.from_vertices(cfg.obstacles)
    rng = np.random.default_rng([n, len(name)])
    for _ in range(6):
        pos, vel, attractor, speeds = random_state(rng, n, cfg, obstacles)
        draws = np.random.default_rng(rng.integers(2 ** 32))
        u, w = ref.draws(ref.clone_rng(draws), n, cfg)
        fast = fast_velocity(pos, vel, attractor, speeds, obstacles, cfg, draws)
        slow = ref.flocking_velocity(pos, vel, attractor, speeds, obstacles, cfg.arena, cfg, u,
                                     w)
        assert fast.shape == slow.shape == (n, 2)
        assert np.allclose(slow, fast, rtol=RTOL, atol=ATOL), (
            f"{name}, n={n}: max |diff| {np.abs(slow - fast).max():.3g}\npos={pos.tolist()}")
        # Within each robot's speed, as the fast path promises.
        assert np.all(np.hypot(*slow.T) <= speeds * (1 + 1e-12))


def test_states_exercise_every_branch():
    """The random states do reach danger, boundaries, close pairs and lone robots."""
    cfg = BASE
    obstacles = ObstacleSet.from_vertices(cfg.obstacles)
    rng = np.random.default_rng(7)
    seen = dict(danger=0, near_boundary=0, close=0, alone=0, obstacle_first=0)
    half = 0.5 * (cfg.avoidance_distance - 2 * cfg.radius)
    for n in POPULATIONS:
        for _ in range(4):
            pos = random_state(rng, n, cfg.replace(sensing_range=1.0), obstacles)[0]
            nb = b.neighbourhood(pos, 1.0, cfg.avoidance_distance)
            env = b.surroundings(pos, obstacles, cfg.arena)
            robot_gap = (nb.dist_to(nb.nearest) - 2 * cfg.radius if n > 1
                         else np.full(n, np.inf))
            gap = np.minimum(robot_gap, env.boundary_dist - cfg.radius)
            seen["danger"] += int((gap < half).sum())
            seen["near_boundary"] += int((env.boundary_dist < cfg.avoidance_distance).sum())
            seen["close"] += int(nb.close.sum())
            seen["alone"] += int((nb.count == 0).sum())
            seen["obstacle_first"] += int((env.obstacle_dist < env.walls.min(axis=1)).sum())
    assert all(v > 0 for v in seen.values()), seen


def test_fixed_draws_and_cloned_generator_give_the_same_fast_velocities():
    cfg = BASE
    obstacles = ObstacleSet.from_vertices(cfg.obstacles)
    rng = np.random.default_rng(3)
    pos, vel, attractor, speeds = random_state(rng, 30, cfg, obstacles)
    g = np.random.default_rng(99)
    u, w = ref.draws(ref.clone_rng(g), 30, cfg)
    a = fast_velocity(pos, vel, attractor, speeds, obstacles, cfg, g)
    c = fast_velocity(pos, vel, attractor, speeds, obstacles, cfg, ref.FixedDraws(u, w))
    assert np.array_equal(a, c)


def test_special_states():
    """Coincident robots, exact contact, robots equidistant from two walls."""
    cfg = BASE.replace(obstacles=[])
    obstacles = ObstacleSet.from_vertices([])
    r = cfg.radius
    cases = [
        np.array([[5.0, 5.0], [5.0, 5.0]]),                                # coincident
        np.array([[5.0, 5.0], [5.0 + 2 * r, 5.0], [5.0, 5.0 + 2 * r]]),    # contact
        np.array([[r + 0.1, r + 0.1], [9.0, 9.0], [10 - r, 10 - r]]),      # corners
        np.array([[r, 5.0], [5.0, 10 - r]]),                               # touching walls
        np.array([[2.0, 2.0], [2.0 + 3.5, 2.0], [2.0, 2.0 + 3.5 + 1e-9]]),  # range edge
    ]
    rng = np.random.default_rng(5)
    for pos in cases:
        n = len(pos)
        for _ in range(5):
            vel = rng.normal(0, 0.1, (n, 2))
            attractor = rng.uniform(0, 10, (n, 2))
            speeds = np.full(n, cfg.max_speed)
            u = rng.random(n)
            fast = fast_velocity(pos, vel, attractor, speeds, obstacles, cfg, ref.FixedDraws(u))
            slow = ref.flocking_velocity(pos, vel, attractor, speeds, None, cfg.arena, cfg, u, u)
            assert np.allclose(slow, fast, rtol=RTOL, atol=ATOL), pos.tolist()


@pytest.mark.parametrize("n", [1, 4, 20, 45])
def test_batched_velocities_agree(n):
    """The batch path (B, n, 2) with one generator per run matches the reference."""
    cfg = BASE
    obstacles = ObstacleSet.from_vertices(cfg.obstacles)
    rng = np.random.default_rng(n)
    B = 5
    states = [random_state(rng, n, cfg, obstacles) for _ in range(B)]
    pos, vel, attractor, speeds = (np.stack(x) for x in zip(*states))
    gens = [np.random.default_rng(100 + k) for k in range(B)]
    draws = [ref.draws(ref.clone_rng(g), n, cfg) for g in gens]
    fast = fast_velocity(pos, vel, attractor, speeds, obstacles, cfg, gens)
    for k in range(B):
        slow = ref.flocking_velocity(pos[k], vel[k], attractor[k], speeds[k], obstacles,
                                     cfg.arena, cfg, *draws[k])
        assert np.allclose(slow, fast[k], rtol=RTOL, atol=ATOL)


@pytest.mark.skipif(not hasattr(b, "sparse_neighbourhood"),
                    reason="no sparse (k-d tree) neighbourhood in behaviors yet")
@pytest.mark.parametrize("n", [1, 2, 13, 60])
def test_sparse_neighbourhood_velocities_agree(n):
    for name, cfg in CONFIGS[:3]:
        obstacles = ObstacleSet.from_vertices(cfg.obstacles)
        rng = np.random.default_rng([n, 11])
        for _ in range(4):
            pos, vel, attractor, speeds = random_state(rng, n, cfg, obstacles)
            u = rng.random(n)
            nb = b.sparse_neighbourhood(pos, cfg.sensing_range, cfg.avoidance_distance)
            env = b.surroundings(pos, obstacles, cfg.arena)
            fast = b.flocking_velocity(vel, attractor, speeds, nb, env, cfg, ref.FixedDraws(u))
            slow = ref.flocking_velocity(pos, vel, attractor, speeds, obstacles, cfg.arena,
                                         cfg, u, u)
            assert np.allclose(slow, fast, rtol=RTOL, atol=ATOL), (name, pos.tolist())


@pytest.mark.parametrize("n", [2, 10, 40])
def test_safe_move_agrees_on_crowded_moves(n):
    """Moves up to nearly a radius long, so many robots are halved or stopped."""
    cfg = BASE
    world = fs.make_world(cfg)
    rng = np.random.default_rng([n, 2])
    scales = []
    for _ in range(8):
        pos = random_state(rng, n, cfg, world.obstacles)[0]
        vel = rng.normal(0, 1, (n, 2))
        vel *= (rng.uniform(0, 0.95 * cfg.radius, n) / np.hypot(*vel.T))[:, None] / cfg.dt
        fast = fs.safe_move(pos, vel, cfg.dt, world, cfg.radius)[0]
        slow, scale = ref.safe_move(pos, vel, cfg.dt, world.obstacles, world.arena, cfg.radius)
        assert np.allclose(slow, fast, rtol=RTOL, atol=ATOL)
        scales.append(scale)
    scales = np.concatenate(scales)
    if n >= 10:
        assert (scales == 0.5).any() and (scales == 0.0).any() and (scales == 1.0).any()


def _step_cases():
    yield "default-5", {"robots": 5}
    yield "default-30", {"robots": 30}
    yield "default-60", {"robots": 60, "start_region": (0.4, 5.0, 5.4, 9.6)}
    yield "waypoints-20", {"robots": 20, "strategy": "waypoints"}
    yield "no-obstacles-15", {"robots": 15, "obstacles": []}
    yield "random-speeds-25", {"robots": 25, "speed_mode": "random"}
    yield "bounce-10", {"robots": 10, "moving_obstacles": [
        {"index": 0, "rule": "bounce", "velocity": (0.3, 0.1)}]}
    yield "jump-10", {"robots": 10, "moving_obstacles": [
        {"index": 0, "rule": "jump", "period": 0.05}]}
    if hasattr(fs, "uses_sparse"):
        yield "sparse-30", {"robots": 30, "neighbourhood": "sparse"}


def _same_state(slow, fast):
    return (np.allclose(slow.pos, fast.pos, rtol=RTOL, atol=ATOL)
            and np.allclose(slow.vel, fast.vel, rtol=RTOL, atol=1e-10)
            and np.array_equal(np.asarray(slow.nav), np.asarray(fast.nav))
            and slow.steps == fast.steps and math.isclose(slow.t, fast.t))


@pytest.mark.parametrize("name, overrides", list(_step_cases()))
def test_steps_agree(name, overrides):
    """From each fast state, the reference step gives the same next state; and a
    reference chain of steps follows the fast chain."""
    cfg = config.load_config(overrides=overrides)
    world = fs.make_world(cfg)
    rng = np.random.default_rng(42)
    state = fs.init_state(cfg, world, rng)
    chain = ref.ref_state(state)
    chain_rng = ref.clone_rng(rng)
    moved_obstacle = False
    for k in range(40):
        slow = ref.step(state, cfg, world, ref.clone_rng(rng))
        if k < 25:
            chain = ref.step(chain, cfg, world, chain_rng)
        state = fs.step(state, cfg, world, rng)
        assert _same_state(slow, state), f"{name}: step {k + 1} differs"
        if k < 25:
            assert _same_state(chain, state), f"{name}: chained step {k + 1} differs"
        moved_obstacle |= state.obstacles is not world.obstacles
        assert state.min_separation >= 2 * cfg.radius and state.min_clearance >= 0
    if cfg.moving_obstacles:
        assert moved_obstacle


@pytest.mark.skipif(not hasattr(config, "scaled_overrides") or not hasattr(fs, "uses_sparse"),
                    reason="no scaled scenario family / sparse path yet")
def test_big_swarm_step_agrees():
    """Above sparse_above the step takes the k-d tree path on its own; still the same."""
    cfg = config.load_config(overrides=config.scaled_overrides(1200))
    assert fs.uses_sparse(cfg)
    world = fs.make_world(cfg)
    rng = np.random.default_rng(8)
    state = fs.init_state(cfg, world, rng)
    for _ in range(3):
        state = fs.step(state, cfg, world, rng)
    slow = ref.step(state, cfg, world, ref.clone_rng(rng))
    state = fs.step(state, cfg, world, rng)
    assert _same_state(slow, state)
