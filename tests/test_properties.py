"""Invariants under random scenarios (hypothesis), and degenerate hand-made states.

Random arenas (4-15 m a side, anywhere in the plane), random disjoint axis-aligned
rectangles placed by construction, populations of 1 to 150, random weights
(zeros included), speeds, time steps, strategies, neighbourhood kinds and seeds.
At every recorded step of a short run:

* no two robots overlap (``pdist >= 2 r``),
* no robot overlaps an obstacle (signed ``ObstacleSet.clearance >= r``) or a wall
  (``wall_clearance >= r``),
* no robot moves faster than its own cruising speed, nor than ``max_speed``,
* every position and velocity is finite.

Permuting the robots permutes every behaviour's output and a whole step's
result (with the per-robot random draws permuted alike). Degenerate states
(coincident robots, a robot alone, zero weights, a symmetric ring where the
behaviours cancel) give finite outputs.

Budgets are small (``max_examples``) so the file runs in well under a minute.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, assume, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from scipy.spatial.distance import pdist  # noqa: E402

import behaviors as b  # noqa: E402
import config  # noqa: E402
import flocking_sim as fs  # noqa: E402
from obstacles import ObstacleSet, wall_clearance  # noqa: E402

SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow])
SPEED_SLACK = 1 + 1e-9      # vel = (new - old) / dt rounds; the Runner allows the same


# --------------------------------------------------------------------------------------
# Random scenarios
# --------------------------------------------------------------------------------------
def weights():
    return st.one_of(st.just(0.0), st.floats(0.0, 5.0, allow_nan=False))


@st.composite
def scenarios(draw, max_robots=150):
    """Overrides for config.load_config: a valid random scenario, built to be valid.

    The arena is cut into a grid of at least two cells, each at least 1 m a side.
    One cell is the start region, another holds the target at its centre, and every other
    cell holds at most one rectangle that keeps at least 5 % of the cell free on
    each side, so the rectangles are disjoint, inside the arena and clear of the
    start region and the target.
    """
    profile = draw(st.sampled_from(sorted(config.PROFILES)))
    r = config.PROFILES[profile]["radius"]
    max_speed = config.PROFILES[profile]["max_speed"]
    width = draw(st.floats(4.0, 15.0))
    height = draw(st.floats(4.0, 15.0))
    x0 = draw(st.floats(-20.0, 20.0))
    y0 = draw(st.floats(-20.0, 20.0))
    arena = (x0, x0 + width, y0, y0 + height)
    cols = draw(st.integers(1, min(4, int(width))))
    rows = draw(st.integers(2 if cols == 1 else 1, min(4, int(height))))
    cw, ch = width / cols, height / rows
    cells = [(c, k) for c in range(cols) for k in range(rows)]
    start_cell = draw(st.sampled_from(cells))
    target_cell = draw(st.sampled_from([c for c in cells if c != start_cell]))

    def cell_box(cell, inset):
        c, k = cell
        return (x0 + c * cw + inset * cw, x0 + (c + 1) * cw - inset * cw,
                y0 + k * ch + inset * ch, y0 + (k + 1) * ch - inset * ch)

    obstacles = []
    free_cells = []
    for cell in cells:
        if cell in (start_cell, target_cell) or not draw(st.booleans()):
            free_cells.append(cell)
            continue
        left = draw(st.floats(0.05, 0.6))
        right = draw(st.floats(0.05, 0.95 - left))
        bottom = draw(st.floats(0.05, 0.6))
        top = draw(st.floats(0.05, 0.95 - bottom))
        bx0, _, by0, _ = cell_box(cell, 0.0)
        w = cw * (1.0 - left - right)
        h = ch * (1.0 - bottom - top)
        obstacles.append((bx0 + left * cw, by0 + bottom * ch, w, h))
    start_region = cell_box(start_cell, 0.02)
    tx = x0 + (target_cell[0] + 0.5) * cw
    ty = y0 + (target_cell[1] + 0.5) * ch

    # Populations that random sequential addition places easily: disc area at most
    # 25 % of the start region.
    area = (start_region[1] - start_region[0]) * (start_region[3] - start_region[2])
    fits = int(0.25 * area / (math.pi * r * r))
    cap = max(1, min(max_robots, fits))
    robots = draw(st.one_of(st.just(cap), st.integers(1, cap)))

    avoidance = draw(st.floats(2 * r * 1.2, 1.2))
    sensing = draw(st.floats(avoidance, 5.0))
    margin = avoidance - 2 * r
    dt_limit = min(0.25 * margin / max_speed, 0.99 * r / max_speed)
    dt = min(draw(st.sampled_from([0.005, 0.01, 0.02, 0.05, 0.1])), 0.99 * dt_limit)
    multiplier = draw(st.floats(0.05, 1.0))
    mode = draw(st.sampled_from(["constant", "random"]))
    # Route points a robot can stand on (a point within a radius of a wall or obstacle
    # is an input error): anywhere in a cell without an obstacle, 0.25 m from its edges.
    route = []
    for cell in draw(st.lists(st.sampled_from(free_cells), max_size=3)):
        bx0, bx1, by0, by1 = cell_box(cell, 0.0)
        route.append((draw(st.floats(bx0 + 0.25, bx1 - 0.25)),
                      draw(st.floats(by0 + 0.25, by1 - 0.25))))
    return {
        "robot_profile": profile,
        "arena": arena,
        "start_region": start_region,
        "obstacles": obstacles,
        "target": (tx, ty),
        "route": route,
        "robots": robots,
        "avoidance_distance": avoidance,
        "sensing_range": sensing,
        "dt": dt,
        "speed_mode": mode,
        "speed_multiplier": multiplier,
        "speed_multiplier_min": draw(st.floats(0.0, 1.0)) * multiplier,
        "weight_safe_wandering": draw(weights()),
        "weight_following": draw(weights()),
        "weight_aggregation": draw(weights()),
        "weight_dispersion": draw(weights()),
        "weight_homing": draw(weights()),
        "strategy": draw(st.sampled_from(["reactive", "waypoints", "potential_field"])),
        "neighbourhood": draw(st.sampled_from(["dense", "sparse"])),
        "completion": draw(st.sampled_from(config.COMPLETIONS)),
    }


def assert_invariants(traj, cfg, speeds):
    """The safety invariant, speed limits and finiteness at every recorded step."""
    positions, velocities = traj["positions"], traj["velocities"]
    assert np.all(np.isfinite(positions)), "non-finite position"
    assert np.all(np.isfinite(velocities)), "non-finite velocity"
    r = cfg.radius
    obstacles = ObstacleSet.from_vertices(cfg.obstacles)
    for k, pos in enumerate(positions):
        if len(pos) > 1:
            assert pdist(pos).min() >= 2 * r, f"robots overlap at record {k}"
        assert wall_clearance(pos, cfg.arena).min() >= r, f"robot in a wall at record {k}"
        if len(obstacles):
            assert obstacles.clearance(pos).min() >= r, f"robot in an obstacle at record {k}"
    speed = np.hypot(velocities[..., 0], velocities[..., 1])
    # The recorded velocity is (new - old) / dt: the subtraction rounds to the
    # positions' last bit, which matters for very slow robots.
    rounding = 4 * np.finfo(float).eps * max(1.0, float(np.abs(positions).max())) / cfg.dt
    limit = speeds[None, :] * SPEED_SLACK + rounding
    assert np.all(speed <= limit), "faster than its cruising speed"
    assert np.all(speed <= cfg.max_speed * SPEED_SLACK + rounding), "faster than max_speed"


def run_steps(cfg, seed, steps):
    """A recorded run of at most ``steps`` steps; None if the robots cannot be placed."""
    try:
        runner = fs.Runner(cfg, seed=seed, record=True, max_time=steps * cfg.dt)
    except fs.SimulationError:
        return None
    while not runner.done:
        runner.advance(steps)
    return runner


@settings(max_examples=100, **SETTINGS)
@given(overrides=scenarios(), seed=st.integers(0, 2**32 - 1), steps=st.integers(20, 50))
def test_random_scenarios_keep_every_invariant_at_every_step(overrides, seed, steps):
    cfg = config.load_config(overrides=overrides)
    runner = run_steps(cfg, seed, steps)
    assume(runner is not None)
    result = runner.result()
    traj = result.trajectory
    assert traj["positions"].shape[1] == cfg.robots
    assert len(traj["positions"]) == result.summary["steps"] + 1   # every step recorded
    assert_invariants(traj, cfg, runner.state.speeds)
    assert result.summary["violations"] == 0
    assert np.all(runner.state.speeds <= cfg.speed_multiplier * cfg.max_speed * SPEED_SLACK)


@settings(max_examples=15, **SETTINGS)
@given(overrides=scenarios(max_robots=60), seed=st.integers(0, 2**32 - 1))
def test_random_scenarios_with_a_planner(overrides, seed):
    overrides = dict(overrides, strategy="astar", grid_resolution=0.2)
    try:
        cfg = config.load_config(overrides=overrides)
        runner = run_steps(cfg, seed, 20)
    except config.ConfigError:       # the start region or target walled in by the grid
        runner = None
    assume(runner is not None)
    assert_invariants(runner.result().trajectory, cfg, runner.state.speeds)


# --------------------------------------------------------------------------------------
# Permutations
# --------------------------------------------------------------------------------------
class FixedDraws(np.random.Generator):
    """A Generator whose ``random(shape)`` returns given numbers (one per robot per step)."""

    def __init__(self, draws):
        super().__init__(np.random.PCG64(0))
        self.draws = [np.asarray(d, dtype=float) for d in draws]

    def random(self, size=None, dtype=np.float64, out=None):
        d = self.draws.pop(0)
        assert d.shape == tuple(np.atleast_1d(size)), (d.shape, size)
        return d.copy()


@st.composite
def swarm_states(draw):
    """Random positions, velocities, attractors and geometry for the behaviour functions.

    Positions are continuous random numbers from a drawn seed, so no two distances
    tie (a tie would let argmin pick a different nearest robot after a permutation).
    """
    seed = draw(st.integers(0, 2**32 - 1))
    n = draw(st.integers(1, 80))
    spread = draw(st.floats(0.3, 12.0))
    rng = np.random.default_rng(seed)
    arena = (0.0, spread + 2.0, 0.0, spread + 2.0)
    pos = 1.0 + rng.random((n, 2)) * spread
    vel = rng.normal(size=(n, 2)) * 0.1
    attractor = rng.random((n, 2)) * spread
    attractor[rng.random(n) < 0.3] = np.nan                # some robots sense no landmark
    obstacles = []
    if draw(st.booleans()):
        c = 1.0 + spread / 2
        obstacles = [((c - 0.3, c - 0.2), (c + 0.4, c - 0.2), (c + 0.4, c + 0.3), (c - 0.3, c + 0.3))]
    speeds = 0.22 * (0.2 + 0.8 * rng.random(n))
    return pos, vel, attractor, speeds, arena, ObstacleSet.from_vertices(obstacles), rng


def permutation(draw_data, n):
    return np.asarray(draw_data.draw(st.permutations(range(n))), dtype=int)


def _close(a, b):
    np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)


@settings(max_examples=60, **SETTINGS)
@given(state=swarm_states(), data=st.data(), sparse=st.booleans())
def test_permuting_robots_permutes_every_behaviour(state, data, sparse):
    pos, vel, attractor, speeds, arena, obstacles, rng = state
    n = len(pos)
    p = permutation(data, n)
    cfg = config.load_config(overrides={"weight_following": data.draw(weights()),
                                        "weight_aggregation": data.draw(weights()),
                                        "weight_dispersion": data.draw(weights()),
                                        "weight_homing": data.draw(weights()),
                                        "weight_safe_wandering": data.draw(weights())})
    make_nb = b.sparse_neighbourhood if sparse else b.neighbourhood
    nb = make_nb(pos, cfg.sensing_range, cfg.avoidance_distance)
    nbp = make_nb(pos[p], cfg.sensing_range, cfg.avoidance_distance)
    env = b.surroundings(pos, obstacles, arena)
    envp = b.surroundings(pos[p], obstacles, arena)
    _close(nbp.count, nb.count[p])
    _close(envp.boundary_dist, env.boundary_dist[p])
    _close(b.aggregation_velocity(nbp, cfg.avoidance_distance),
           b.aggregation_velocity(nb, cfg.avoidance_distance)[p])
    _close(b.dispersion_velocity(nbp, cfg.radius, cfg.avoidance_distance),
           b.dispersion_velocity(nb, cfg.radius, cfg.avoidance_distance)[p])
    _close(b.following_velocity(nbp, vel[p], cfg.max_speed),
           b.following_velocity(nb, vel, cfg.max_speed)[p])
    _close(b.homing_velocity(pos[p], attractor[p]), b.homing_velocity(pos, attractor)[p])
    # The random escape direction is one draw per robot in order: give the
    # permuted swarm the permuted draws.
    u, w = rng.random(n), rng.random(n)
    _close(b.safe_wandering_velocity(nbp, envp, cfg.radius, cfg.avoidance_distance,
                                     FixedDraws([u[p]])),
           b.safe_wandering_velocity(nb, env, cfg.radius, cfg.avoidance_distance,
                                     FixedDraws([u]))[p])
    _close(b.wandering_velocity(nbp, vel[p], attractor[p], 0.02, FixedDraws([w[p]])),
           b.wandering_velocity(nb, vel, attractor, 0.02, FixedDraws([w]))[p])
    _close(b.flocking_velocity(vel[p], attractor[p], speeds[p], nbp, envp, cfg,
                               FixedDraws([u[p], w[p]])),
           b.flocking_velocity(vel, attractor, speeds, nb, env, cfg, FixedDraws([u, w]))[p])


def state_at(cfg, world, pos, vel, nav=None):
    """A hand-made State at positions ``pos`` (n, 2) with velocities ``vel``."""
    pos = np.asarray(pos, dtype=float)
    vel = np.asarray(vel, dtype=float)
    n = len(pos)
    env = b.surroundings(pos, world.obstacles, world.arena)
    pair_dist = pdist(pos)
    return fs.State(0.0, 0, pos, vel, world.strategy.init(pos) if nav is None else nav,
                    np.full(n, cfg.speed_multiplier * cfg.max_speed), pair_dist, env,
                    float(pair_dist.min()) if n > 1 else math.inf,
                    float(env.clearance(cfg.radius).min()), world.obstacles,
                    np.zeros((len(world.obstacles), 2)))


@settings(max_examples=25, **SETTINGS)
@given(overrides=scenarios(max_robots=80), seed=st.integers(0, 2**32 - 1), data=st.data())
def test_permuting_robots_permutes_a_whole_step(overrides, seed, data):
    overrides = dict(overrides, strategy=data.draw(st.sampled_from(["reactive", "waypoints"])),
                     neighbourhood="dense")
    cfg = config.load_config(overrides=overrides)
    runner = run_steps(cfg, seed, 5)      # a few steps in, so velocities are the flock's own
    assume(runner is not None)
    s = runner.state
    n = len(s.pos)
    p = permutation(data, n)
    world = runner.world
    sp = dataclasses.replace(state_at(cfg, world, s.pos[p], s.vel[p], s.nav[p]),
                             speeds=s.speeds[p])
    u, w = np.random.default_rng(seed).random((2, n))
    out = fs.step(s, cfg, world, FixedDraws([u, w]))
    outp = fs.step(sp, cfg, world, FixedDraws([u[p], w[p]]))
    _close(outp.pos, out.pos[p])
    _close(outp.vel, out.vel[p])
    assert np.array_equal(outp.nav, out.nav[p])


# --------------------------------------------------------------------------------------
# Degenerate hand-made states
# --------------------------------------------------------------------------------------
def open_world(**overrides):
    base = {"obstacles": [], "route": [], "target": (5.0, 5.0), "strategy": "waypoints",
            "start_region": (1.0, 9.0, 1.0, 9.0)}
    cfg = config.load_config(overrides={**base, **overrides})
    return cfg, fs.make_world(cfg)


def all_behaviours(cfg, pos, vel, attractor, obstacles=None, arena=(0.0, 10.0, 0.0, 10.0)):
    pos = np.asarray(pos, dtype=float)
    vel = np.asarray(vel, dtype=float)
    n = len(pos)
    obstacles = obstacles or ObstacleSet.from_vertices([])
    out = {}
    for kind, make_nb in (("dense", b.neighbourhood), ("sparse", b.sparse_neighbourhood)):
        nb = make_nb(pos, cfg.sensing_range, cfg.avoidance_distance)
        env = b.surroundings(pos, obstacles, arena)
        speeds = np.full(n, cfg.max_speed)
        rng = np.random.default_rng(0)
        out[kind] = {
            "aggregation": b.aggregation_velocity(nb, cfg.avoidance_distance),
            "dispersion": b.dispersion_velocity(nb, cfg.radius, cfg.avoidance_distance),
            "following": b.following_velocity(nb, vel, cfg.max_speed),
            "homing": b.homing_velocity(pos, attractor),
            "safe_wandering": b.safe_wandering_velocity(nb, env, cfg.radius,
                                                        cfg.avoidance_distance, rng),
            "flocking": b.flocking_velocity(vel, attractor, speeds, nb, env, cfg, rng),
        }
    return out


def assert_finite(outputs):
    for kind, values in outputs.items():
        for name, v in values.items():
            assert np.all(np.isfinite(v)), f"{kind} {name}: {v}"


def test_robots_exactly_on_top_of_each_other_give_finite_behaviours():
    cfg, _ = open_world()
    pos = [[5.0, 5.0], [5.0, 5.0], [5.0, 5.0], [6.0, 5.0]]
    vel = [[0.1, 0.0], [0.0, 0.1], [0.0, 0.0], [0.0, 0.0]]
    attractor = np.array([[5.0, 5.0], [8.0, 8.0], [np.nan, np.nan], [5.0, 5.0]])
    outputs = all_behaviours(cfg, pos, vel, attractor)
    assert_finite(outputs)
    for kind in outputs:
        # Homing onto the robot's own position has no direction: zero, not NaN.
        assert np.array_equal(outputs[kind]["homing"][0], [0.0, 0.0])
        # Coincident robots escape: the random safe-wandering move is a unit vector.
        assert np.linalg.norm(outputs[kind]["safe_wandering"][0]) > 0.5
        assert np.all(np.linalg.norm(outputs[kind]["flocking"], axis=1) <= cfg.max_speed * SPEED_SLACK)


def test_a_step_from_coincident_robots_is_finite_and_separates_or_holds_them():
    cfg, world = open_world(weight_homing=0.0)
    s = state_at(cfg, world, [[5.0, 5.0], [5.0, 5.0], [7.0, 7.0]], np.zeros((3, 2)))
    rng = np.random.default_rng(1)
    for _ in range(20):
        s = fs.step(s, cfg, world, rng)
        assert np.all(np.isfinite(s.pos)) and np.all(np.isfinite(s.vel))
    # The third robot was never in conflict; it is still clear of everyone.
    assert np.linalg.norm(s.pos[2] - s.pos[0]) >= 2 * cfg.radius


def test_a_robot_alone_has_only_homing_and_walls():
    cfg, _ = open_world()
    outputs = all_behaviours(cfg, [[5.0, 5.0]], [[0.1, 0.0]], np.array([[8.0, 5.0]]))
    assert_finite(outputs)
    for kind, out in outputs.items():
        for name in ("aggregation", "dispersion", "following", "safe_wandering"):
            assert np.array_equal(out[name], np.zeros((1, 2))), (kind, name)
        np.testing.assert_allclose(out["homing"], [[1.0, 0.0]])
        np.testing.assert_allclose(out["flocking"], [[cfg.max_speed, 0.0]])


def test_a_robot_alone_runs_safely():
    cfg = config.load_config(overrides={"robots": 1})
    runner = run_steps(cfg, 3, 200)
    assert_invariants(runner.result().trajectory, cfg, runner.state.speeds)
    assert runner.result().summary["violations"] == 0


def test_zero_weights_leave_the_swarm_still_and_finite():
    zero = {f"weight_{w}": 0.0 for w in ("safe_wandering", "following", "aggregation",
                                         "dispersion", "homing", "wandering")}
    # The paper's robots (no inertia): nothing asked, nothing moves from the first step.
    cfg = config.load_config(overrides={"robots": 20, "max_acceleration": 0.0,
                                        "max_turn_rate": 0.0, **zero})
    runner = run_steps(cfg, 0, 30)
    traj = runner.result().trajectory
    assert_invariants(traj, cfg, runner.state.speeds)
    assert np.array_equal(traj["positions"][-1], traj["positions"][0])
    assert np.all(traj["velocities"][1:] == 0.0)


@pytest.mark.parametrize("n", [2, 3, 6, 12])
def test_a_symmetric_ring_cancels_and_stays_symmetric(n):
    """n robots on a circle, with one more at its centre, target at the centre.

    The centre robot's neighbours are symmetric about it: aggregation, dispersion
    and following cancel, homing has no direction (it stands on the target), so
    its desired velocity is zero, not NaN. On the ring every robot's desired
    velocity is the same vector rotated by its angle.
    """
    cfg, world = open_world(target=(5.0, 5.0))
    angles = 2 * np.pi * np.arange(n) / n
    ring = 5.0 + 0.45 * np.column_stack([np.cos(angles), np.sin(angles)])
    tangent = 0.1 * np.column_stack([-np.sin(angles), np.cos(angles)])   # a rotating ring
    pos = np.vstack([ring, [[5.0, 5.0]]])
    vel = np.vstack([tangent, [[0.0, 0.0]]])
    attractor = np.tile([5.0, 5.0], (n + 1, 1))
    outputs = all_behaviours(cfg, pos, vel, attractor)
    assert_finite(outputs)
    for kind, out in outputs.items():
        for name in ("aggregation", "dispersion", "following", "homing"):
            assert np.linalg.norm(out[name][n]) < 1e-12, (kind, name, out[name][n])
        # Rotate each ring robot's vectors back by its angle: all the same.
        c, s = np.cos(-angles), np.sin(-angles)
        for name in ("aggregation", "dispersion", "following", "homing"):
            v = out[name][:n]
            back = np.column_stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1]])
            np.testing.assert_allclose(back, np.tile(back[0], (n, 1)), atol=1e-12,
                                       err_msg=f"{kind} {name}")
    # Stepping the ring (homing and aggregation pull it in, dispersion pushes it out)
    # keeps every invariant.
    s = state_at(cfg, world, pos, vel)
    rng = np.random.default_rng(2)
    positions, velocities = [s.pos], [s.vel]
    for _ in range(100):
        s = fs.step(s, cfg, world, rng)
        positions.append(s.pos)
        velocities.append(s.vel)
    traj = {"positions": np.array(positions), "velocities": np.array(velocities)}
    assert_invariants(traj, cfg, s.speeds)
