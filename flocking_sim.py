"""Flocking simulation of a TurtleBot3 swarm: state, one step, a run, the command line.

A simulation is state plus pure functions::

    cfg = config.load_config()
    world = make_world(cfg)
    rng = np.random.default_rng(cfg.seed)
    state = init_state(cfg, world, rng)
    while not done:
        state = step(state, cfg, world, rng)

or simply ``result = run(cfg)``. The simulation never draws; the video renderer
(``render.py``) only reads states or a recorded trajectory.

Run ``python flocking_sim.py --help`` for the command line.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.distance import pdist

import config as config_module
from behaviors import flocking_velocity
from config import Config, ConfigError
from navigation import make_strategy, strategy_names, STRATEGY_HELP
from obstacles import ObstacleSet, validate_obstacles, wall_clearance

TRAJECTORY_FORMAT = "flocking-sim-trajectory-1"


class SimulationError(ConfigError):
    """The scenario cannot be simulated as given (for example robots that do not fit)."""


# --------------------------------------------------------------------------------------
# World and state
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class World:
    """Everything static about a scenario: arena, obstacles, strategy, target."""

    cfg: Config
    obstacles: ObstacleSet
    strategy: object
    target: np.ndarray          # (2,) metres
    arena: tuple                # (xmin, xmax, ymin, ymax) metres


@dataclass(frozen=True)
class State:
    """The swarm at one instant.

    Attributes
    ----------
    t : float, seconds
    steps : int
    pos : (n, 2) float, metres
    vel : (n, 2) float, m/s (the velocity of the last move)
    nav : per-robot navigation state of the strategy, (n,) int for route strategies
    speeds : (n,) float, m/s, each robot's cruising speed (multiplier x max speed)
    min_separation : float, metres, smallest centre distance now
    min_clearance : float, metres, smallest gap from a robot's edge to a wall or obstacle
    """

    t: float
    steps: int
    pos: np.ndarray
    vel: np.ndarray
    nav: np.ndarray
    speeds: np.ndarray
    min_separation: float
    min_clearance: float


def make_world(cfg: Config) -> World:
    """Validate the geometry of ``cfg`` and build the static world."""
    validate_obstacles(cfg.obstacles, cfg.arena, cfg.start_region, cfg.target, cfg.radius)
    xmin, xmax, ymin, ymax = cfg.arena
    tx, ty = cfg.target
    if not (xmin + cfg.radius <= tx <= xmax - cfg.radius
            and ymin + cfg.radius <= ty <= ymax - cfg.radius):
        raise ConfigError(f"target: {cfg.target} is outside the arena {cfg.arena}")
    sx0, sx1, sy0, sy1 = cfg.start_region
    if sx0 < xmin or sx1 > xmax or sy0 < ymin or sy1 > ymax:
        raise ConfigError(f"start_region: {cfg.start_region} is not inside the arena "
                          f"{cfg.arena}")
    for i, p in enumerate(cfg.route):
        if not (xmin <= p[0] <= xmax and ymin <= p[1] <= ymax):
            raise ConfigError(f"route[{i}]: {p} is outside the arena {cfg.arena}")
    obstacles = ObstacleSet.from_vertices(cfg.obstacles)
    world = World(cfg, obstacles, None, np.asarray(cfg.target, dtype=float), cfg.arena)
    strategy = make_strategy(cfg, world)
    return World(cfg, obstacles, strategy, world.target, cfg.arena)


def _clearances(pos: np.ndarray, world: World, radius: float) -> np.ndarray:
    """Gap between each robot's edge and the nearest wall or obstacle, (n,) metres."""
    gap = wall_clearance(pos, world.arena) - radius
    if len(world.obstacles):
        gap = np.minimum(gap, world.obstacles.clearance(pos) - radius)
    return gap


def place_robots(cfg: Config, world: World, rng: np.random.Generator) -> np.ndarray:
    """Random non-overlapping positions in the start region's free space, (n, 2) metres.

    Random sequential addition: candidates are drawn uniformly in the start region
    and kept when they clear walls, obstacles and every robot already placed.
    """
    n = cfg.robots
    r = cfg.radius
    sx0, sx1, sy0, sy1 = cfg.start_region
    placed = np.empty((n, 2))
    count = 0
    budget = 200 * n + 1000
    batch = max(64, 4 * n)
    while count < n and budget > 0:
        cand = np.column_stack([rng.uniform(sx0, sx1, batch), rng.uniform(sy0, sy1, batch)])
        budget -= batch
        cand = cand[_clearances(cand, world, r) >= 0.0]
        for c in cand:
            if count:
                d2 = np.sum((placed[:count] - c) ** 2, axis=1)
                if d2.min() < (2.0 * r) ** 2:
                    continue
            placed[count] = c
            count += 1
            if count == n:
                break
    if count < n:
        raise SimulationError(f"robots: could only place {count} of {n} robots without "
                              f"overlap in the start region {cfg.start_region}; enlarge "
                              f"start_region or use fewer robots")
    return placed


def init_state(cfg: Config, world: World, rng: np.random.Generator) -> State:
    """Initial positions and velocities, random within the configured ranges."""
    pos = place_robots(cfg, world, rng)
    n = len(pos)
    if cfg.speed_mode == "random":
        multiplier = rng.uniform(cfg.speed_multiplier_min, cfg.speed_multiplier, n)
    else:
        multiplier = np.full(n, cfg.speed_multiplier)
    speeds = multiplier * cfg.max_speed
    heading = rng.uniform(0.0, 2.0 * np.pi, n)
    vel = np.column_stack([np.cos(heading), np.sin(heading)]) * (speeds * rng.random(n))[:, None]
    nav = world.strategy.init(pos)
    sep = float(pdist(pos).min()) if n > 1 else math.inf
    clear = float(_clearances(pos, world, cfg.radius).min())
    return State(0.0, 0, pos, vel, nav, speeds, sep, clear)


# --------------------------------------------------------------------------------------
# One step
# --------------------------------------------------------------------------------------
def safe_move(pos: np.ndarray, vel: np.ndarray, dt: float, world: World, radius: float):
    """Move every robot by ``vel * dt`` unless that breaks the safety invariant.

    A robot whose move would bring it within 2 x radius of another robot, or
    within radius of a wall or obstacle, has its move halved, and if that still
    fails, cancelled. Robots that stay put were safe before the step, so the
    loop ends with every robot safe. Returns new positions (n, 2), the smallest
    centre distance, and the smallest clearance.
    """
    n = len(pos)
    scale = np.ones(n)
    diameter = 2.0 * radius
    iu = np.triu_indices(n, 1) if n > 1 else None
    while True:
        new = pos + (scale * dt)[:, None] * vel
        clear = _clearances(new, world, radius)
        bad = clear < 0.0
        sep = math.inf
        if n > 1:
            d = pdist(new)
            sep = float(d.min())
            if sep < diameter:
                pairs = d < diameter
                bad[iu[0][pairs]] = True
                bad[iu[1][pairs]] = True
        bad &= scale > 0.0
        if not bad.any():
            return new, sep, float(clear.min())
        scale[bad] = np.where(scale[bad] == 1.0, 0.5, 0.0)


def step(state: State, cfg: Config, world: World, rng: np.random.Generator) -> State:
    """Advance the swarm by one time step ``cfg.dt``: ``step(state) -> state``."""
    attractor, nav = world.strategy.attractors(state.pos, state.nav)
    desired, _ = flocking_velocity(state.pos, state.vel, attractor, state.speeds,
                                   world.obstacles, cfg, rng)
    new, sep, clear = safe_move(state.pos, desired, cfg.dt, world, cfg.radius)
    vel = (new - state.pos) / cfg.dt
    steps = state.steps + 1
    return State(steps * cfg.dt, steps, new, vel, nav, state.speeds, sep, clear)


# --------------------------------------------------------------------------------------
# Task completion
# --------------------------------------------------------------------------------------
ARRIVALS = ("centroid", "first", "fraction", "all")


def arrival_flags(pos: np.ndarray, cfg: Config, target: np.ndarray) -> dict:
    """Which completion rules hold for positions ``pos`` (n, 2): dict of bool."""
    d = np.linalg.norm(pos - target, axis=1)
    inside = d <= cfg.target_region_radius
    return {
        "centroid": bool(np.linalg.norm(pos.mean(axis=0) - target) <= cfg.target_tolerance),
        "first": bool((d <= cfg.target_tolerance).any()),
        "fraction": bool(inside.mean() >= cfg.completion_fraction),
        "all": bool(inside.all()),
    }


@dataclass
class RunResult:
    """Summary of one run and, if recorded, its trajectory (plain arrays)."""

    summary: dict
    trajectory: dict | None = None
    final_state: State | None = field(default=None, repr=False)


def run(cfg: Config, seed: int | None = None, record: bool = True, record_every: int | None = None,
        max_time: float | None = None, on_step=None) -> RunResult:
    """Simulate until the task is complete or the time cap is reached.

    Parameters
    ----------
    cfg : Config
    seed : int, optional
        Seed of the run's one random generator (default ``cfg.seed``).
    record : bool
        Keep the trajectory (every ``record_every`` steps, and the last state).
    on_step : callable(state) -> None, optional
        Called after every step (for progress or live rendering).
    """
    seed = cfg.seed if seed is None else int(seed)
    record_every = cfg.record_every if record_every is None else int(record_every)
    if record_every < 1:
        raise ConfigError(f"record_every: must be >= 1, got {record_every}")
    max_time = cfg.max_time if max_time is None else float(max_time)
    wall0 = time.perf_counter()
    world = make_world(cfg)
    rng = np.random.default_rng(seed)
    state = init_state(cfg, world, rng)
    max_steps = int(round(max_time / cfg.dt))

    arrivals = {k: math.nan for k in ARRIVALS}
    min_sep, min_clear = state.min_separation, state.min_clearance
    violations = 0
    times, positions, velocities = [], [], []

    def keep(s):
        times.append(s.t)
        positions.append(s.pos)
        velocities.append(s.vel)

    def check(s):
        nonlocal violations
        for key, hit in arrival_flags(s.pos, cfg, world.target).items():
            if hit and math.isnan(arrivals[key]):
                arrivals[key] = s.t
        speed = np.linalg.norm(s.vel, axis=1)
        violations += int(s.min_separation < 2 * cfg.radius) + int(s.min_clearance < 0)
        violations += int((speed > cfg.max_speed * (1 + 1e-9)).sum())

    check(state)
    if record:
        keep(state)
    while not arrivals[cfg.completion] >= 0 and state.steps < max_steps:
        state = step(state, cfg, world, rng)
        min_sep = min(min_sep, state.min_separation)
        min_clear = min(min_clear, state.min_clearance)
        check(state)
        if record and (state.steps % record_every == 0):
            keep(state)
        if on_step is not None:
            on_step(state)
    if record and times[-1] != state.t:
        keep(state)

    success = not math.isnan(arrivals[cfg.completion])
    summary = {
        "robots": cfg.robots,
        "seed": seed,
        "strategy": cfg.strategy,
        "completion": cfg.completion,
        "success": success,
        "time_to_target_s": arrivals[cfg.completion] if success else math.nan,
        "first_arrival_s": arrivals["first"],
        "centroid_arrival_s": arrivals["centroid"],
        "fraction_arrival_s": arrivals["fraction"],
        "all_arrived_s": arrivals["all"],
        "sim_time_s": state.t,
        "steps": state.steps,
        "min_separation_m": min_sep,
        "min_clearance_m": min_clear,
        "violations": violations,
        "wall_s": time.perf_counter() - wall0,
    }
    trajectory = None
    if record:
        vertices, sizes = world.obstacles.vertex_arrays()
        trajectory = {
            "format": np.array(TRAJECTORY_FORMAT),
            "t": np.asarray(times),
            "positions": np.asarray(positions),
            "velocities": np.asarray(velocities),
            "radius": np.array(cfg.radius),
            "bounds": np.asarray(cfg.arena, dtype=float),
            "obstacle_vertices": vertices,
            "obstacle_sizes": sizes,
            "target": world.target.copy(),
            "route": np.asarray(cfg.route, dtype=float).reshape(-1, 2),
            "strategy": np.array(cfg.strategy),
            "sensing_range": np.array(cfg.sensing_range),
            "target_tolerance": np.array(cfg.target_tolerance),
            "seed": np.array(seed),
            "success": np.array(success),
            "time_to_target": np.array(summary["time_to_target_s"]),
        }
    return RunResult(summary, trajectory, state)


# --------------------------------------------------------------------------------------
# Trajectory files
# --------------------------------------------------------------------------------------
TRAJECTORY_KEYS = ("t", "positions", "velocities", "radius", "bounds", "obstacle_vertices",
                   "obstacle_sizes", "target", "seed", "success", "time_to_target")


def atomic_write(path: str, write) -> None:
    """Write through ``write(tmp_path)`` to a temporary name, then rename into place."""
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        raise ConfigError(f"{path}: cannot write: directory {directory} does not exist")
    base, ext = os.path.splitext(os.path.basename(path))
    tmp = os.path.join(directory, f".{base}.partial-{os.getpid()}{ext}")
    try:
        write(tmp)
        os.replace(tmp, path)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot write: {exc.strerror or exc}") from None
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def save_trajectory(path: str, trajectory: dict) -> None:
    """Save a recorded trajectory as ``.npz`` (plain arrays, no pickles)."""
    if not str(path).endswith(".npz"):
        raise ConfigError(f"--save-trajectory {path}: the file name must end in .npz")
    atomic_write(str(path), lambda tmp: np.savez_compressed(tmp, **trajectory))


def load_trajectory(path: str) -> dict:
    """Load and check a trajectory file written by :func:`save_trajectory`."""
    try:
        with np.load(path, allow_pickle=False) as data:
            traj = {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise ConfigError(f"{path}: trajectory file not found") from None
    except (OSError, ValueError, EOFError) as exc:
        raise ConfigError(f"{path}: not a readable trajectory .npz file ({exc})") from None
    except Exception as exc:  # zipfile.BadZipFile and friends
        raise ConfigError(f"{path}: not a readable trajectory .npz file ({exc})") from None
    missing = [k for k in TRAJECTORY_KEYS if k not in traj]
    if missing:
        raise ConfigError(f"{path}: not a flocking-sim trajectory (missing {', '.join(missing)})")
    pos = traj["positions"]
    if pos.ndim != 3 or pos.shape[2] != 2 or len(traj["t"]) != len(pos):
        raise ConfigError(f"{path}: positions must have shape (T, n, 2) matching t")
    return traj


# --------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------
class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit code 2, no usage dump
        self.exit(2, f"error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="flocking-sim",
                description="Simulate a flocking swarm of TurtleBot3 robots (config.py "
                            "holds the scenario; options override it).")
    p.add_argument("--robots", type=int, help="number of robots (config ROBOTS)")
    p.add_argument("--seed", type=int, help="master random seed (config SEED)")
    p.add_argument("--scenario", metavar="FILE", help="TOML scenario file overriding config.py")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE",
                   help="override one config constant (repeatable), e.g. --set dt=0.02")
    p.add_argument("--strategy", help="navigation strategy; 'help' lists them")
    p.add_argument("--max-time", type=float, metavar="SECONDS", help="simulated-time cap")
    p.add_argument("--no-video", action="store_true", help="simulate only, write no video")
    p.add_argument("--output", metavar="PATH", help="video file (.mp4 or .gif)")
    p.add_argument("--save-trajectory", metavar="PATH.npz", help="write the trajectory")
    p.add_argument("--record-every", type=int, metavar="K",
                   help="keep every K-th step in the trajectory (default 1)")
    p.add_argument("--json", action="store_true", help="print one JSON summary line on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress or human-readable output")
    return p


def _json_value(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return _json_value(v.item())
    return v


def config_from_args(args) -> Config:
    overrides = {}
    if args.robots is not None:
        overrides["robots"] = args.robots
    if args.seed is not None:
        overrides["seed"] = args.seed
    if args.strategy is not None:
        overrides["strategy"] = args.strategy
    if args.max_time is not None:
        overrides["max_time"] = args.max_time
    if args.record_every is not None:
        overrides["record_every"] = args.record_every
    return config_module.load_config(args.scenario, args.sets, overrides)


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.strategy == "help":
        for name, text in STRATEGY_HELP.items():
            print(f"{name:12s} {text}")
        return 0
    try:
        cfg = config_from_args(args)
        world = make_world(cfg)  # validate geometry before anything runs
        del world
        if not args.no_video:
            raise ConfigError("video output is not available yet; use --no-video")
        result = run(cfg)
        if args.save_trajectory:
            save_trajectory(args.save_trajectory, result.trajectory)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    summary = {k: _json_value(v) for k, v in result.summary.items()}
    if args.json:
        print(json.dumps(summary))
    elif not args.quiet:
        s = result.summary
        status = (f"reached the target at {s['time_to_target_s']:.2f} s" if s["success"]
                  else f"did not reach the target within {s['sim_time_s']:.0f} s")
        print(f"{s['robots']} robots, strategy {s['strategy']}, seed {s['seed']}: {status}; "
              f"{s['steps']} steps in {s['wall_s']:.1f} s wall; min separation "
              f"{s['min_separation_m']:.3f} m, min clearance {s['min_clearance_m']:.3f} m, "
              f"violations {s['violations']}")
    return 0


def main_entry() -> None:
    """Console-script entry point (``flocking-sim``)."""
    sys.exit(main())


if __name__ == "__main__":
    main_entry()
