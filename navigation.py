"""Navigation strategies: where each robot wants to go.

A strategy turns positions into one attractor per robot, which the homing
behaviour steers towards, so the five behaviours and their weights stay the same
whichever strategy runs. The interface::

    strategy = make_strategy(cfg, world)
    nav = strategy.init(pos)                     # per-robot navigation state
    attractor, nav = strategy.attractors(pos, nav)

``attractor`` is (n, 2), metres; a NaN row means "no attractor": that robot
senses nothing to home on and keeps moving by following its neighbours.

Strategies
----------
``waypoints``
    An explicit ordered route of coordinates known to every robot.
``reactive``
    The paper's experiment: the route points are intensity landmarks. A robot
    senses only landmarks within its sensing range, with intensity
    ``exp(-distance / landmark_decay)``, and steers by what it senses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from config import ConfigError


class NavigationError(ConfigError):
    """A strategy cannot be built for this scenario (unknown name, unreachable target)."""


@dataclass(frozen=True)
class RouteStrategy:
    """Follow an ordered list of points ending at the target, one index per robot.

    Each robot keeps ``nav[i]``, the index of the route point it heads for. It moves
    on to the next point when within ``reach`` of the current one, or when it
    senses the next point more strongly than the current one (it is already past
    the current one). Robots only sense points within ``sensing_range`` (infinite
    for explicit waypoints).

    Attributes
    ----------
    points : (m, 2) float, metres; the last one is the target
    reach : float, metres
    sensing_range : float, metres
    decay : float, metres, landmark intensity length scale
    """

    name: str
    points: np.ndarray
    reach: float
    sensing_range: float
    decay: float

    def init(self, pos: np.ndarray) -> np.ndarray:
        """Every robot starts heading for the first route point: (n,) int."""
        return np.zeros(len(pos), dtype=np.int64)

    def intensity(self, pos: np.ndarray) -> np.ndarray:
        """Sensed intensity of every route point at every robot, (n, m); 0 when out of range."""
        d = np.linalg.norm(pos[:, None, :] - self.points[None, :, :], axis=2)
        return np.where(d <= self.sensing_range, np.exp(-d / self.decay), 0.0)

    def attractors(self, pos: np.ndarray, nav: np.ndarray):
        n = len(pos)
        last = len(self.points) - 1
        rows = np.arange(n)
        dx = pos[:, 0:1] - self.points[:, 0]
        dy = pos[:, 1:2] - self.points[:, 1]
        d = np.sqrt(dx * dx + dy * dy)                                         # (n, m)
        sensed = d <= self.sensing_range
        cur = nav
        nxt = np.minimum(cur + 1, last)
        d_cur, d_nxt = d[rows, cur], d[rows, nxt]
        # Move on only towards a point it can sense, so nobody is left with nothing.
        passed = sensed[rows, nxt] & ((d_cur < self.reach) | (d_nxt < d_cur))
        nav = np.where((cur < last) & passed, nxt, cur)
        attractor = self.points[nav].copy()
        attractor[~sensed[rows, nav]] = np.nan
        return attractor, nav


STRATEGY_HELP = {
    "reactive": "intensity landmarks along the route, sensed within sensing range (paper)",
    "waypoints": "explicit route coordinates known to every robot",
}


def strategy_names():
    return tuple(STRATEGY_HELP)


def make_strategy(cfg, world=None):
    """Build the strategy named by ``cfg.strategy`` for this scenario."""
    points = np.array(list(cfg.route) + [cfg.target], dtype=float).reshape(-1, 2)
    if cfg.strategy == "waypoints":
        return RouteStrategy("waypoints", points, cfg.waypoint_reach, np.inf, cfg.landmark_decay)
    if cfg.strategy == "reactive":
        return RouteStrategy("reactive", points, cfg.waypoint_reach, cfg.sensing_range,
                             cfg.landmark_decay)
    raise NavigationError(f"strategy: unknown strategy {cfg.strategy!r}; choose one of "
                          f"{', '.join(strategy_names())}")
