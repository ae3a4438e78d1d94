"""Batched replicates: many independent runs of one scenario stepped as one array.

A sweep runs hundreds of replicates of the same population. Stepping them one
at a time pays numpy's per-call overhead once per run and step; stepping B runs
together as arrays of shape (B, n, 2) pays it once per step for all of them.
Each run keeps its own random generator, finished runs drop out of the batch, and
every run gives bitwise the same result as :func:`flocking_sim.run` with the same
seed (the behaviours use the same element-wise arithmetic at any batch size;
tests/test_batch.py checks success, arrival times and trajectories).

    results = run_batch(cfg, seeds=[11, 12, 13, 14])    # list of RunResult

Moving obstacles, and strategies whose state is not per robot, run each
replicate's navigation separately but still share the batched behaviours.
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np

from behaviors import (DenseBuffers, Surroundings, flocking_velocity, nearest_by_squares,
                       neighbourhood, norms, pair_squares, surroundings)
from config import Config, ConfigError
from flocking_sim import (ARRIVALS, RunResult, arrival_flags, back_off, init_state,
                          make_world, run_summary, sim_time, trajectory_dict, uses_sparse)


def batch_supported(cfg: Config) -> bool:
    """Whether :func:`run_batch` can run this scenario: no moving obstacles, and the
    dense neighbourhood (big swarms, on the k-d tree path, run one at a time)."""
    return not cfg.moving_obstacles and not uses_sparse(cfg)


def _stack_env(envs) -> Surroundings:
    return Surroundings(*(np.stack([getattr(e, f) for e in envs]) for f in
                          ("walls", "obstacle_dist", "obstacle_normal", "boundary_dist",
                           "boundary_normal")))


def _take_env(env: Surroundings, keep: np.ndarray) -> Surroundings:
    return Surroundings(env.walls[keep], env.obstacle_dist[keep], env.obstacle_normal[keep],
                        env.boundary_dist[keep], env.boundary_normal[keep])


class BlockRandom:
    """Per-run uniform draws for a batch, taken from each run's Generator in blocks.

    ``Generator.random`` gives the same numbers in the same order whether drawn
    n at a time or block x n at once, so a run's stream is unchanged; drawing a
    block every ``block`` steps saves a Python call per run per step.
    """

    def __init__(self, rngs, block: int = 256):
        self.rngs = list(rngs)
        self.block = block
        self._buffer = None
        self._next = 0

    def keep(self, mask: np.ndarray) -> None:
        """Drop the runs where ``mask`` is False."""
        self.rngs = [g for g, k in zip(self.rngs, mask) if k]
        if self._buffer is not None:
            self._buffer = self._buffer[mask]

    def draw(self, shape) -> np.ndarray:
        B, n = shape
        if self._buffer is None or self._next == self.block:
            self._buffer = np.stack([g.random(self.block * n).reshape(self.block, n)
                                     for g in self.rngs])
            self._next = 0
        out = self._buffer[:, self._next]
        self._next += 1
        return out


class RunView(NamedTuple):
    """One run of a batch at one step, as ``on_step`` callbacks see it."""

    t: float
    steps: int
    pos: np.ndarray
    vel: np.ndarray
    min_clearance: float


def safe_move_batch(pos: np.ndarray, vel: np.ndarray, dt: float, world, radius: float,
                    buffers: DenseBuffers | None = None, out: np.ndarray | None = None):
    """:func:`flocking_sim.safe_move` for a batch: pos, vel (B, n, 2).

    ``buffers`` and ``out`` (a (B, n, n) array not holding anything still needed)
    may pass where to compute the distances.

    Returns new positions (B, n, 2), squared distance matrices (B, n, n) with inf
    on the diagonal (:func:`behaviors.pair_squares`), Surroundings, each robot's
    nearest other robot (B, n) and the distance to it (B, n, inf when alone).
    """
    n = pos.shape[-2]
    diameter = 2.0 * radius
    move = vel * dt
    scale = None
    scratch = None if buffers is None else buffers.scratch[:len(pos)]
    while True:
        new = pos + move if scale is None else pos + scale[..., None] * move
        env = surroundings(new, world.obstacles, world.arena)
        # Each robot's nearest robot: the next step's neighbourhood needs it, and the
        # nearest distance decides the safety check and separation.
        dist, nearest, nearest_dist = _squares_and_nearest(new, out, scratch)
        bad = env.boundary_dist < radius
        if n > 1:
            bad |= nearest_dist < diameter
        scale = back_off(scale, bad)
        if scale is None:
            return new, dist, env, nearest, nearest_dist


def _squares_and_nearest(pos: np.ndarray, out=None, scratch=None):
    """Squared distances of positions (B, n, 2) with inf on the diagonal (a robot is
    never its own neighbour), each robot's nearest robot and the distance to it."""
    n = pos.shape[-2]
    squares = pair_squares(pos, out, scratch)
    squares[..., np.arange(n), np.arange(n)] = np.inf
    return (squares,) + nearest_by_squares(squares)


class BatchRunner:
    """Step the runs with ``seeds`` together until each is done.

    Parameters
    ----------
    cfg : Config
    seeds : sequence of int, one run each
    record : bool
        Keep each run's trajectory (every ``record_every`` steps and the last state).
    max_time : float, optional
        Simulated-time cap in seconds (default ``cfg.max_time``).
    on_step : sequence of callables, optional
        One per seed, each called after every step of its run (and once at the
        start) with a :class:`RunView` of that run, like ``Runner``'s ``on_step``.
    on_step_every : int
        Call ``on_step`` only at the start, every ``on_step_every``-th step and at
        each run's last step (a callback that samples every k steps and keeps the
        last state, such as ``metrics.MetricsRecorder(every=k)``, sees the same).
    """

    def __init__(self, cfg: Config, seeds, record: bool = False,
                 record_every: int | None = None, max_time: float | None = None,
                 on_step=None, on_step_every: int = 1):
        if not batch_supported(cfg):
            raise ConfigError("the batched engine runs neither moving obstacles nor the "
                              "sparse (k-d tree) neighbourhood; run the replicates one at a "
                              "time")
        self.cfg = cfg
        self.seeds = [int(s) for s in seeds]
        self.record = record
        self.record_every = cfg.record_every if record_every is None else int(record_every)
        max_time = cfg.max_time if max_time is None else float(max_time)
        self.max_steps = int(round(max_time / cfg.dt))
        self._wall0 = time.perf_counter()
        self.world = make_world(cfg)
        rngs = [np.random.default_rng(s) for s in self.seeds]
        states = [init_state(cfg, self.world, rng) for rng in rngs]
        self.rngs = BlockRandom(rngs)
        B = len(states)
        n = cfg.robots
        # Strategies whose state is per robot (route, planned route) run all replicates
        # as one flat population; others (the potential field) one replicate at a time.
        self.flat_nav = bool(getattr(self.world.strategy, "robots_independent", False))
        self.active = np.arange(B)
        self.steps = 0
        self.pos = np.stack([s.pos for s in states])
        self.vel = np.stack([s.vel for s in states])
        self.speeds = np.stack([s.speeds for s in states])
        self.nav = np.stack([s.nav for s in states]) if self.flat_nav else [s.nav for s in states]
        self.buffers = DenseBuffers(B, n)
        # Squared distances (behaviors.pair_squares): the square roots are taken only
        # where a behaviour needs a distance, and give the single run's bits.
        self.dist, self.nearest, _ = _squares_and_nearest(self.pos, self.buffers.dist,
                                                          self.buffers.scratch)
        self.env = _stack_env([s.env for s in states])
        self.arrivals = np.full((B, len(ARRIVALS)), math.nan)
        self.min_separation = np.array([s.min_separation for s in states])
        self.min_clearance = np.array([s.min_clearance for s in states])
        self.violations = np.zeros(B, dtype=np.int64)
        self.results: list[RunResult | None] = [None] * B
        self.on_step = list(on_step) if on_step is not None else None
        self.on_step_every = int(on_step_every)
        if self.on_step_every < 1:
            raise ValueError(f"on_step_every: must be >= 1, got {on_step_every}")
        if self.on_step is not None and len(self.on_step) != B:
            raise ValueError(f"on_step: need one callable per seed ({B}), "
                             f"got {len(self.on_step)}")
        self._traj = [([], [], []) for _ in range(B)]
        self._check(np.array([s.min_separation for s in states]),
                    np.array([s.min_clearance for s in states]))
        if record:
            for b in range(B):
                self._keep(b, 0.0, self.pos[b], self.vel[b])
        self._clear = self.min_clearance.copy()
        self._notified = True
        self._notify(self._clear)
        self._retire()

    # ----------------------------------------------------------------------------------
    def _keep(self, run: int, t: float, pos, vel) -> None:
        times, positions, velocities = self._traj[run]
        times.append(t)
        positions.append(pos.copy())
        velocities.append(vel.copy())

    def _check(self, sep: np.ndarray, clear: np.ndarray) -> None:
        """Arrivals and safety bookkeeping for the active runs, as Runner._check does."""
        cfg = self.cfg
        t = sim_time(self.steps, cfg.dt)
        flags = arrival_flags(self.pos, cfg, self.world.target)
        rows = self.active
        for k, key in enumerate(ARRIVALS):
            hit = flags[key] & np.isnan(self.arrivals[rows, k])
            self.arrivals[rows[hit], k] = t
        speed = norms(self.vel)
        self.violations[rows] += (sep < 2 * cfg.radius).astype(np.int64)
        self.violations[rows] += (clear < 0).astype(np.int64)
        self.violations[rows] += (speed > cfg.max_speed * (1 + 1e-9)).sum(axis=-1)
        self.min_separation[rows] = np.minimum(self.min_separation[rows], sep)
        self.min_clearance[rows] = np.minimum(self.min_clearance[rows], clear)

    def _notify(self, clear: np.ndarray, rows=None) -> None:
        """Call on_step for the active runs (or the positions ``rows`` among them)."""
        if self.on_step is None:
            return
        t = sim_time(self.steps, self.cfg.dt)
        for i in range(len(self.active)) if rows is None else rows:
            self.on_step[self.active[i]](RunView(t, self.steps, self.pos[i], self.vel[i],
                                                 float(clear[i])))

    def _retire(self) -> None:
        """Finish runs whose completion rule holds or whose time is up; drop them."""
        if len(self.active) == 0:
            return
        k = ARRIVALS.index(self.cfg.completion)
        done = ~np.isnan(self.arrivals[self.active, k])
        if self.steps >= self.max_steps:
            done[:] = True
        if not done.any():
            return
        if not self._notified:
            self._notify(self._clear, np.flatnonzero(done))     # their last state
        t = sim_time(self.steps, self.cfg.dt)
        share = (time.perf_counter() - self._wall0) / len(self.seeds)
        for i in np.flatnonzero(done):
            run = int(self.active[i])
            arrivals = dict(zip(ARRIVALS, self.arrivals[run].tolist()))
            summary = run_summary(self.cfg, self.seeds[run], arrivals, t, self.steps,
                                  float(self.min_separation[run]),
                                  float(self.min_clearance[run]),
                                  int(self.violations[run]), share)
            trajectory = None
            if self.record:
                times, _, _ = self._traj[run]
                if times[-1] != t:
                    self._keep(run, t, self.pos[i], self.vel[i])
                trajectory = self._trajectory(run, summary)
            self.results[run] = RunResult(summary, trajectory, None)
        keep = ~done
        self.active = self.active[keep]
        self.pos, self.vel, self.speeds = self.pos[keep], self.vel[keep], self.speeds[keep]
        k = int(keep.sum())
        self.dist[:k] = self.dist[keep]       # stay in the buffer: its first k runs
        self.dist = self.dist[:k]
        self.nearest = self.nearest[keep]
        self.env = _take_env(self.env, keep)
        self.nav = self.nav[keep] if self.flat_nav else [v for v, k in zip(self.nav, keep) if k]
        self.rngs.keep(keep)

    @property
    def done(self) -> bool:
        return len(self.active) == 0

    def _attractors(self):
        strategy = self.world.strategy
        if self.flat_nav:
            B, n = self.pos.shape[:2]
            attractor, nav = strategy.attractors(self.pos.reshape(B * n, 2),
                                                 self.nav.reshape(B * n))
            return attractor.reshape(B, n, 2), nav.reshape(B, n)
        pairs = [strategy.attractors(p, v) for p, v in zip(self.pos, self.nav)]
        return np.stack([a for a, _ in pairs]), [v for _, v in pairs]

    def step(self) -> None:
        """Advance every active run by one time step."""
        cfg = self.cfg
        attractor, self.nav = self._attractors()
        nb = neighbourhood(self.pos, cfg.sensing_range, cfg.avoidance_distance, self.dist,
                           diagonal_masked=True, nearest=self.nearest, buffers=self.buffers,
                           squared=True)
        desired = flocking_velocity(self.vel, attractor, self.speeds, nb, self.env, cfg,
                                    self.rngs)
        # The new distances go where this step's were (no longer needed).
        new, self.dist, self.env, self.nearest, nearest_dist = safe_move_batch(
            self.pos, desired, cfg.dt, self.world, cfg.radius, self.buffers, self.dist)
        self.vel = (new - self.pos) / cfg.dt
        self.pos = new
        self.steps += 1
        n = self.pos.shape[1]
        if n > 1:
            sep = nearest_dist.min(axis=-1)
        else:
            sep = np.full(len(self.active), math.inf)
        clear = self.env.boundary_dist.min(axis=-1) - cfg.radius
        self._check(sep, clear)
        if self.record and self.steps % self.record_every == 0:
            t = sim_time(self.steps, cfg.dt)
            for i, run in enumerate(self.active):
                self._keep(int(run), t, self.pos[i], self.vel[i])
        self._clear = clear
        self._notified = self.steps % self.on_step_every == 0
        if self._notified:
            self._notify(clear)
        self._retire()

    def run(self) -> list:
        while not self.done:
            self.step()
        return self.results

    def _trajectory(self, run: int, summary: dict) -> dict:
        times, positions, velocities = self._traj[run]
        return trajectory_dict(self.cfg, self.world, times, positions, velocities, summary)


def run_batch(cfg: Config, seeds, record: bool = False, record_every: int | None = None,
              max_time: float | None = None, on_step=None, on_step_every: int = 1) -> list:
    """Run one replicate per seed, batched; returns a RunResult per seed, in order."""
    return BatchRunner(cfg, seeds, record, record_every, max_time, on_step,
                       on_step_every).run()
