"""Flocking quality metrics from positions and velocities, vectorised over all robots.

Every metric is a pure function of one instant of the swarm:

=================  =====================================================================
order              polarisation, ``|sum of unit velocities| / n`` over moving robots;
                   1 = all heading the same way, about 0 = headings cancel out
cohesion radius    largest distance of a robot from the flock centroid, metres
fragments          connected components of the sensing graph (edge when two robots
                   are within ``sensing_range``); 1 = one flock
min separation     smallest centre-to-centre distance, metres (collision < 2 x radius)
clearance          smallest gap between a robot's edge and a wall or obstacle, metres
                   (collision < 0)
lattice deviation  mean ``(d_ij - d)^2`` over neighbour pairs for a target spacing ``d``
turn rate          how fast each moving robot's heading turned over one step, rad/s
                   (:func:`turn_rates`); a TurtleBot3 Burger turns at most 2.84 rad/s
=================  =====================================================================

:class:`MetricsRecorder` is an ``on_step`` callable for :func:`flocking_sim.run`: it
keeps the metrics every few steps and writes them as CSV. This module reads only
positions, velocities and the static geometry; it never imports the simulator.

Example
-------
>>> import numpy as np
>>> order(np.array([[0.2, 0.0], [0.1, 0.0]]))
1.0
>>> fragments(np.array([[0.0, 0.0], [1.0, 0.0], [20.0, 0.0]]), sensing_range=3.5)
2
"""

from __future__ import annotations

import csv
import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial.distance import pdist

from config import PROFILES
from motion import AT_REST
from obstacles import ObstacleSet, clearance_at
from outputs import atomic_write

# A robot slower than this has no heading: its (cancelled or zero) move says
# nothing about alignment, so it is left out of the order parameter.
STOPPED_SPEED = 1e-9    # [m/s]

# Columns of a metrics time series, in file order.
COLUMNS = ("t_s", "step", "order", "cohesion_radius_m", "fragments", "min_separation_m",
           "min_clearance_m", "mean_speed_mps", "moving_fraction", "centroid_x_m",
           "centroid_y_m", "centroid_to_target_m", "median_turn_rate_radps",
           "turning_within_limit")
# The turn rate a TurtleBot3 Burger can reach (ROBOTIS specification), rad/s: the
# yardstick of ``turning_within_limit``.
TURN_LIMIT = PROFILES["burger"]["max_turn_rate"]
# Speeds below this (m/s) have no heading to turn.
TURNING_SPEED = AT_REST


# --------------------------------------------------------------------------------------
# One-instant metrics
# --------------------------------------------------------------------------------------
def order(vel: np.ndarray) -> float:
    """Polarisation of velocities ``vel`` (n, 2), m/s: ``|sum of unit velocities| / m``
    over the ``m`` robots faster than :data:`STOPPED_SPEED`, in [0, 1]; NaN when no
    robot moves, since stopped robots have no heading."""
    vel = np.asarray(vel, dtype=float).reshape(-1, 2)
    speed = np.hypot(vel[:, 0], vel[:, 1])
    moving = speed > STOPPED_SPEED
    m = int(moving.sum())
    if m == 0:
        return math.nan
    unit = vel[moving] / speed[moving, None]
    value = float(np.hypot(*unit.sum(axis=0))) / m
    return min(value, 1.0)  # rounding can push a perfectly aligned flock past 1


def cohesion_radius(pos: np.ndarray) -> float:
    """Largest distance of a robot from the centroid of ``pos`` (n, 2), metres (0 for
    one robot, NaN for none)."""
    pos = np.asarray(pos, dtype=float).reshape(-1, 2)
    if len(pos) == 0:
        return math.nan
    off = pos - pos.mean(axis=0)
    return float(np.hypot(off[:, 0], off[:, 1]).max())


@functools.lru_cache(maxsize=64)
def _pairs(n: int):
    """Row and column of each entry of a condensed distance vector, int32 (cached)."""
    i, j = np.triu_indices(n, 1)
    return i.astype(np.int32), j.astype(np.int32)


def fragments(pos: np.ndarray, sensing_range: float, dist: np.ndarray | None = None) -> int:
    """Number of connected components of the sensing graph of ``pos`` (n, 2), metres:
    robots ``sensing_range`` metres apart or closer sense each other. ``dist`` may
    pass the condensed distances ``pdist(pos)``, (n (n - 1) / 2,), when computed."""
    pos = np.asarray(pos, dtype=float).reshape(-1, 2)
    n = len(pos)
    if n < 2:
        return n
    if dist is None:
        dist = pdist(pos)
    rows, cols = _pairs(n)
    linked = dist <= sensing_range
    # Upper-triangle CSR built directly (rows are already sorted): far cheaper
    # than a COO round trip, which matters when a recorder calls this often.
    indptr = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(np.bincount(rows[linked], minlength=n), out=indptr[1:])
    graph = csr_matrix((np.ones(int(indptr[-1])), cols[linked], indptr), shape=(n, n))
    count, _ = connected_components(graph, directed=False)
    return int(count)


def min_separation(pos: np.ndarray, dist: np.ndarray | None = None) -> float:
    """Smallest centre-to-centre distance of ``pos`` (n, 2), metres (inf for fewer
    than two robots); ``dist`` as for :func:`fragments`."""
    pos = np.asarray(pos, dtype=float).reshape(-1, 2)
    if len(pos) < 2:
        return math.inf
    if dist is None:
        dist = pdist(pos)
    return float(dist.min())


@dataclass(frozen=True)
class Geometry:
    """The static geometry that clearance needs: arena and obstacles.

    Attributes
    ----------
    arena : (xmin, xmax, ymin, ymax), metres
    obstacles : ObstacleSet
    """

    arena: tuple
    obstacles: ObstacleSet

    @classmethod
    def from_config(cls, cfg) -> "Geometry":
        return cls(tuple(cfg.arena), ObstacleSet.from_vertices(cfg.obstacles))


def clearance(pos: np.ndarray, geometry, radius: float) -> float:
    """Smallest gap between the edge of a robot at ``pos`` (n, 2), metres, of body
    ``radius`` m and a wall or obstacle of ``geometry`` (anything with ``.arena`` and
    ``.obstacles``: a :class:`Geometry` or the simulator's ``World``), metres:
    negative when a robot overlaps one, inf for no robots."""
    pos = np.asarray(pos, dtype=float).reshape(-1, 2)
    if len(pos) == 0:
        return math.inf
    return float(clearance_at(pos, geometry.obstacles, geometry.arena).min()) - radius


def lattice_deviation(pos: np.ndarray, spacing: float, sensing_range: float) -> float:
    """Mean squared deviation ``(d_ij - spacing)^2`` over neighbour pairs, square metres
    (NaN when no two robots are within ``sensing_range``)."""
    pos = np.asarray(pos, dtype=float).reshape(-1, 2)
    if len(pos) < 2:
        return math.nan
    dist = pdist(pos)
    pairs = dist <= sensing_range
    if not pairs.any():
        return math.nan
    return float(np.mean((dist[pairs] - spacing) ** 2))


def turn_rates(before: np.ndarray, after: np.ndarray, dt: float) -> np.ndarray:
    """|heading change| / ``dt`` of each robot moving (at least TURNING_SPEED m/s) in
    both velocities ``before`` and ``after`` (n, 2), m/s, one step ``dt`` s apart:
    (m,) rad/s, for the m robots moving in both."""
    moving = ((np.hypot(before[:, 0], before[:, 1]) >= TURNING_SPEED)
              & (np.hypot(after[:, 0], after[:, 1]) >= TURNING_SPEED))
    a = np.arctan2(before[moving, 1], before[moving, 0])
    b = np.arctan2(after[moving, 1], after[moving, 0])
    return np.abs(np.mod(b - a + np.pi, 2.0 * np.pi) - np.pi) / dt


def flock_metrics(pos: np.ndarray, vel: np.ndarray, sensing_range: float,
                  geometry=None, radius: float = 0.0, target=None,
                  min_clearance: float | None = None) -> dict:
    """Every metric of one instant, sharing one ``pdist``.

    Parameters
    ----------
    pos : (n, 2) float, metres
    vel : (n, 2) float, m/s
    sensing_range : float, metres
    geometry : optional, anything with ``.arena`` and ``.obstacles``; without it
        clearance is NaN
    radius : float, metres, robot body radius (for clearance)
    target : (2,) float, metres, optional; without it ``centroid_to_target_m`` is NaN
    min_clearance : float, metres, optional; the clearance if the caller knows it

    Returns a dict with the keys of :data:`COLUMNS` except ``t_s``, ``step`` and the
    turn rates.
    """
    pos = np.asarray(pos, dtype=float).reshape(-1, 2)
    vel = np.asarray(vel, dtype=float).reshape(-1, 2)
    dist = pdist(pos) if len(pos) > 1 else None
    speed = np.hypot(vel[:, 0], vel[:, 1])
    centroid = pos.mean(axis=0) if len(pos) else np.full(2, math.nan)
    if min_clearance is None:
        min_clearance = clearance(pos, geometry, radius) if geometry is not None else math.nan
    to_target = (float(np.hypot(*(centroid - np.asarray(target, dtype=float))))
                 if target is not None else math.nan)
    return {
        "order": order(vel),
        "cohesion_radius_m": cohesion_radius(pos),
        "fragments": fragments(pos, sensing_range, dist),
        "min_separation_m": min_separation(pos, dist),
        "min_clearance_m": float(min_clearance),
        "mean_speed_mps": float(speed.mean()) if len(speed) else math.nan,
        "moving_fraction": float((speed > STOPPED_SPEED).mean()) if len(speed) else math.nan,
        "centroid_x_m": float(centroid[0]),
        "centroid_y_m": float(centroid[1]),
        "centroid_to_target_m": to_target,
    }


# --------------------------------------------------------------------------------------
# Time series during a run
# --------------------------------------------------------------------------------------
class MetricsRecorder:
    """An ``on_step`` callable that keeps the flocking metrics over a run.

    The first state it sees and then every ``every``-th step are recorded; the
    last state seen is added when the rows are read, so the series always ends
    at the end of the run.

    Parameters
    ----------
    cfg : Config
        Supplies sensing range, radius, arena, obstacles and target.
    every : int
        Record every ``every``-th simulation step (default 10, i.e. 0.1 s at dt 0.01).

    Examples
    --------
    >>> recorder = MetricsRecorder(cfg)                      # doctest: +SKIP
    >>> result = flocking_sim.run(cfg, on_step=recorder)     # doctest: +SKIP
    >>> recorder.write_csv("metrics.csv")                    # doctest: +SKIP
    >>> recorder.summary()["mean_order"]                     # doctest: +SKIP
    """

    def __init__(self, cfg, every: int = 10):
        every = int(every)
        if every < 1:
            raise ValueError(f"every: must be >= 1, got {every}")
        self.every = every
        self.sensing_range = float(cfg.sensing_range)
        self.radius = float(cfg.radius)
        self.target = np.asarray(cfg.target, dtype=float)
        self.geometry = Geometry.from_config(cfg)
        self.dt = float(cfg.dt)
        self._rows: list[dict] = []
        self._last = None   # (t, steps, pos, vel, clearance, previous vel, turn rates) now
        self._last_recorded = None  # steps of the latest recorded row

    def __call__(self, state) -> None:
        # The simulator's state already carries its clearance and the velocity before
        # (for turn rates over one step); reuse them when present.
        drive = getattr(state, "drive", None)
        self._last = (state.t, state.steps, state.pos, state.vel,
                      getattr(state, "min_clearance", None),
                      getattr(state, "previous_vel", None),
                      None if drive is None else drive.turn)
        if self._last_recorded is None or state.steps % self.every == 0:
            self._record(*self._last)

    def _record(self, t, steps, pos, vel, min_clearance=None, previous_vel=None,
                turns=None) -> None:
        row = {"t_s": float(t), "step": int(steps)}
        row.update(flock_metrics(pos, vel, self.sensing_range, self.geometry, self.radius,
                                 self.target, min_clearance))
        if turns is not None:       # unicycle robots: their own turn rates (rad/s)
            rates = np.abs(np.asarray(turns, dtype=float).reshape(-1))
        elif previous_vel is not None:
            rates = turn_rates(np.asarray(previous_vel).reshape(-1, 2),
                               np.asarray(vel).reshape(-1, 2), self.dt)
        else:
            rates = np.empty(0)
        row["median_turn_rate_radps"] = float(np.median(rates)) if len(rates) else math.nan
        # A robot turning at the limit turns at it up to rounding: 1e-9 relative slack.
        row["turning_within_limit"] = (float(np.mean(rates <= TURN_LIMIT * (1 + 1e-9)))
                                       if len(rates) else math.nan)
        self._rows.append(row)
        self._last_recorded = steps

    @property
    def rows(self) -> list[dict]:
        """Recorded rows (dicts keyed by :data:`COLUMNS`), ending at the last state seen."""
        if self._last is not None and self._last[1] != self._last_recorded:
            self._record(*self._last)
        return self._rows

    def summary(self) -> dict:
        """Run-level figures from the series.

        ``mean_order`` averages the order after the start (the random initial
        headings are left out) up to the end of the run: the flock in transit.
        ``final_order`` is the order at the end. Fragments, cohesion, separation
        and clearance extremes are over the recorded samples only (the run
        summary has exact per-step separation and clearance). ``transit_order``,
        ``transit_median_turn_rate_radps`` and ``transit_turning_within_limit`` are
        means over the samples of the last 70 % of the run, the flock in transit.
        """
        rows = self.rows
        if not rows:
            nan = math.nan
            return {"mean_order": nan, "final_order": nan, "max_fragments": 0,
                    "final_fragments": 0, "mean_cohesion_radius_m": nan,
                    "max_cohesion_radius_m": nan, "transit_order": nan,
                    "transit_median_turn_rate_radps": nan,
                    "transit_turning_within_limit": nan, "samples": 0}
        orders = np.array([r["order"] for r in rows], dtype=float)
        transit = orders[1:] if len(orders) > 1 else orders
        cohesion = np.array([r["cohesion_radius_m"] for r in rows], dtype=float)
        frags = [r["fragments"] for r in rows]
        late = [r for r in rows if r["t_s"] >= 0.3 * rows[-1]["t_s"]]

        def late_mean(key):
            return _nanmean(np.array([r[key] for r in late], dtype=float))

        return {
            "mean_order": _nanmean(transit),
            "final_order": float(orders[-1]),
            "max_fragments": int(max(frags)),
            "final_fragments": int(frags[-1]),
            "mean_cohesion_radius_m": _nanmean(cohesion),
            "max_cohesion_radius_m": float(np.nanmax(cohesion)) if np.isfinite(cohesion).any()
            else math.nan,
            "transit_order": late_mean("order"),
            "transit_median_turn_rate_radps": late_mean("median_turn_rate_radps"),
            "transit_turning_within_limit": late_mean("turning_within_limit"),
            "samples": len(rows),
        }

    def write_csv(self, path) -> None:
        """Write the series as CSV (header :data:`COLUMNS`), atomically: no half file."""
        rows = self.rows

        def write(tmp):
            with open(tmp, "w", newline="") as fh:
                writer = csv.writer(fh)
                writer.writerow(COLUMNS)
                for row in rows:
                    writer.writerow([_cell(row.get(c, math.nan)) for c in COLUMNS])

        atomic_write(path, write, "metrics")


def _nanmean(values: np.ndarray) -> float:
    finite = values[np.isfinite(values)]
    return float(finite.mean()) if len(finite) else math.nan


def _cell(value) -> str:
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    return str(value)


def read_csv(path) -> dict:
    """Read a metrics CSV written by :meth:`MetricsRecorder.write_csv`.

    Returns
    -------
    dict of column name -> (T,) float array (empty cells are NaN)
    """
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        try:
            header = next(reader)
        except StopIteration:
            raise ValueError(f"{path}: empty file, expected a metrics CSV") from None
        missing = [c for c in ("t_s", "order") if c not in header]
        if missing:
            raise ValueError(f"{path}: not a metrics CSV (missing column "
                             f"{', '.join(missing)})")
        columns = {name: [] for name in header}
        for line_no, record in enumerate(reader, start=2):
            if len(record) != len(header):
                raise ValueError(f"{path}:{line_no}: expected {len(header)} values, "
                                 f"got {len(record)}")
            for name, text in zip(header, record):
                try:
                    columns[name].append(float(text) if text != "" else math.nan)
                except ValueError:
                    raise ValueError(f"{path}:{line_no}: {name}: not a number: "
                                     f"{text!r}") from None
    return {name: np.asarray(values, dtype=float) for name, values in columns.items()}
