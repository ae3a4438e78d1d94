"""Global parameters of the flocking framework and the frozen config built from them.

Edit the constants below to make a new scenario: this module is the user's main
control panel, as the paper's "global variables" were (Section III). Nothing reads
these constants at run time except :func:`default_config`, which freezes them into
a :class:`Config`. Overrides (a TOML scenario file, ``--set NAME=VALUE``) build a
new frozen config; they never reassign the constants.

Units: metres, seconds, metres per second. The arena is an axis-aligned rectangle
given as ``(xmin, xmax, ymin, ymax)``.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import difflib
import math
import os
import re
import sys
from dataclasses import dataclass, field
from typing import Any, Mapping

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised only on Python 3.10
    import tomli as tomllib


class ConfigError(ValueError):
    """A configuration value, name or scenario file is wrong; the message says where."""


class ArgumentParser(argparse.ArgumentParser):
    """The project's command lines: a bad option is one ``error:`` line, exit code 2,
    with no usage dump."""

    def error(self, message):
        self.exit(2, f"error: {message}\n")


# --------------------------------------------------------------------------------------
# Robot profiles (ROBOTIS specifications; the paper models both as holonomic discs)
# --------------------------------------------------------------------------------------
PROFILES = {
    "burger": {"radius": 0.105, "max_speed": 0.22},  # [m], [m/s]
    "waffle_pi": {"radius": 0.17, "max_speed": 0.26},
}

# --------------------------------------------------------------------------------------
# The system (paper, Section IV)
# --------------------------------------------------------------------------------------
ROBOTS = 30                                   # population size n
ROBOT_PROFILE = "burger"                      # "burger" or "waffle_pi"
RADIUS = PROFILES[ROBOT_PROFILE]["radius"]        # [m] body disc, centre at the LiDAR
MAX_SPEED = PROFILES[ROBOT_PROFILE]["max_speed"]  # [m/s] maximum forward speed
SENSING_RANGE = 3.5                           # [m] 360 degree LiDAR range
AVOIDANCE_DISTANCE = 0.5                      # [m] distance that starts the avoidance policy
TARGET_TOLERANCE = 0.5                        # [m] final distance to target
DT = 0.01                                     # [s] simulation time step
MAX_TIME = 600.0                              # [s] simulated-time cap: every run ends
SEED = 0                                      # master seed of the one random generator

# Per-robot speed = multiplier x MAX_SPEED. "constant": every robot uses
# SPEED_MULTIPLIER; "random": each robot draws its multiplier uniformly in
# [SPEED_MULTIPLIER_MIN, SPEED_MULTIPLIER] once at the start.
SPEED_MODE = "constant"
SPEED_MULTIPLIER = 1.0                        # fraction of MAX_SPEED, in (0, 1]
SPEED_MULTIPLIER_MIN = 0.5                    # lower bound for SPEED_MODE = "random"

# --------------------------------------------------------------------------------------
# Behaviour weights (paper: "small homing, high avoidance, moderate aggregation";
# here avoidance outweighs homing three to one and aggregation is half of homing)
# Each behaviour gives a dimensionless vector (1 = full speed); the weighted sum is
# limited to length 1 and scaled by the robot's speed. Homing alone moves a robot
# at full speed, avoidance (dispersion, safe wandering) outweighs it three to one,
# aggregation keeps the flock together without packing it. Measured on the default
# scenario, aggregation 0.5 rather than 1.0 gave one fragment throughout, higher
# order (0.68 vs 0.57 median, 30 robots) and 40 % shorter runs at 100 robots
# (measured before the model changes of 13 Dec 2026; rechecked after them at 30
# robots, seeds 0 and 1: 80.2 and 81.9 s with 0.5 against 120.4 and 116.2 s with 1.0).
# --------------------------------------------------------------------------------------
WEIGHT_SAFE_WANDERING = 3.0                   # walls, obstacles, random escape
WEIGHT_FOLLOWING = 0.5                        # match neighbours' velocity
WEIGHT_AGGREGATION = 0.5                      # towards neighbours' centroid
WEIGHT_DISPERSION = 3.0                       # away from robots closer than AVOIDANCE_DISTANCE
WEIGHT_HOMING = 1.0                           # towards the navigation attractor

# --------------------------------------------------------------------------------------
# The environment W and the obstacles O (disjoint, inside the arena)
# --------------------------------------------------------------------------------------
ARENA = (0.0, 10.0, 0.0, 10.0)                # [m] xmin, xmax, ymin, ymax
START_REGION = (0.4, 4.4, 6.4, 9.6)           # [m] upper-left quarter, xmin, xmax, ymin, ymax
# Each obstacle is a rectangle (x, y, width, height) with (x, y) its lower-left
# corner, or a simple polygon given as a list of at least three (x, y) vertices.
OBSTACLES = (
    (4.9, 7.2, 1.0, 1.2),                     # O1: in the top corridor, the flock passes over it
    (2.0, 1.8, 3.6, 3.4),                     # O2: central block, forces the clockwise route
    ((7.6, 5.0), (8.8, 5.2), (8.6, 6.4), (7.5, 6.0)),  # O3: across the right-hand leg
)

# Moving obstacles (the paper's "dynamic conditions making the obstacles change their
# position every so often"). Each entry names an obstacle by its index in OBSTACLES:
#   {"index": 0, "rule": "bounce", "velocity": (0.05, 0.0)}   # [m/s], bounces off
#       walls, other obstacles and robots
#   {"index": 2, "rule": "jump", "period": 30.0}              # [s], jumps to a random
#       free place every period
# An obstacle never moves onto a robot: a move that would is not made.
MOVING_OBSTACLES = ()

# --------------------------------------------------------------------------------------
# Navigation
# --------------------------------------------------------------------------------------
STRATEGY = "reactive"                         # "reactive" (landmarks) or "waypoints"
TARGET = (7.6, 2.5)                           # [m] the lower-right target point
# Clockwise route: along the top, then down the right side. Used by "waypoints"
# (global coordinates, all known) and, as intensity landmarks sensed only within
# SENSING_RANGE, by "reactive". The target is always the route's last point.
# Consecutive points are less than SENSING_RANGE apart, so a robot standing at
# one landmark senses the next.
ROUTE = (
    (2.6, 8.2),
    (5.4, 9.2),
    (7.9, 8.4),
    (8.4, 6.9),
    (8.2, 4.4),
)
# The paper's "acceptable range to define that it has reached a certain point", +-0.5 m
# (Section II). 1.0 m made runs about 5 % shorter; the paper's value is the default.
WAYPOINT_REACH = 0.5                          # [m] a robot this close to its route point moves on
# Global planners ("dijkstra", "astar") and the potential field ("potential_field").
GRID_RESOLUTION = 0.1                         # [m] occupancy-grid cell size
PLANNER_MARGIN = 0.1                          # [m] obstacle inflation beyond the robot radius
PF_INFLUENCE = 1.0                            # [m] obstacles and walls repel within this distance
PF_REPULSION_GAIN = 1.0                       # repulsion strength relative to attraction
PF_STALL_TIME = 5.0                           # [s] a robot this long without progress escapes

# Task completion: "centroid" (flock centroid within TARGET_TOLERANCE of TARGET),
# "first" (any robot within), "fraction" (COMPLETION_FRACTION of robots within),
# "all" (every robot within TARGET_REGION_RADIUS of TARGET).
COMPLETION = "centroid"
COMPLETION_FRACTION = 0.5
TARGET_REGION_RADIUS = 1.5                    # [m] the target region for "fraction" and "all"

# Recording: keep every RECORD_EVERY-th step in the trajectory.
RECORD_EVERY = 1

# Neighbourhoods: "dense" (pdist + squareform, an n x n matrix), "sparse" (pairs
# within sensing range from a k-d tree), or "auto": sparse above SPARSE_ABOVE robots.
NEIGHBOURHOOD = "auto"
SPARSE_ABOVE = 300                            # measured crossover ~250 robots (benchmarks/)

# --------------------------------------------------------------------------------------
# Controller and plugins
# --------------------------------------------------------------------------------------
# What each robot does with what it senses: "paper" is the weighted sum of the five
# behaviours above (`python flocking_sim.py --controller help` lists the others).
CONTROLLER = "paper"
# User .py files that register behaviours, strategies or controllers (plugins.py);
# a scenario file's `plugins` are relative to that file.
PLUGINS = ()


# --------------------------------------------------------------------------------------
# The frozen config
# --------------------------------------------------------------------------------------
SPEED_MODES = ("constant", "random")
COMPLETIONS = ("centroid", "first", "fraction", "all")
MAX_STEPS = 1e9   # steps one run may take (max_time / dt): a run always ends
NEIGHBOURHOODS = ("auto", "dense", "sparse")


@dataclass(frozen=True)
class Config:
    """Every parameter of one scenario, frozen. Build with :func:`load_config`.

    Field names are the lower-case names of this module's constants.
    """

    robots: int
    robot_profile: str
    radius: float
    max_speed: float
    sensing_range: float
    avoidance_distance: float
    target_tolerance: float
    dt: float
    max_time: float
    seed: int
    speed_mode: str
    speed_multiplier: float
    speed_multiplier_min: float
    weight_safe_wandering: float
    weight_following: float
    weight_aggregation: float
    weight_dispersion: float
    weight_homing: float
    arena: tuple
    start_region: tuple
    obstacles: tuple
    moving_obstacles: tuple
    strategy: str
    target: tuple
    route: tuple
    waypoint_reach: float
    grid_resolution: float
    planner_margin: float
    pf_influence: float
    pf_repulsion_gain: float
    pf_stall_time: float
    completion: str
    completion_fraction: float
    target_region_radius: float
    record_every: int
    neighbourhood: str
    sparse_above: int
    controller: str
    plugins: tuple
    extras: Mapping[str, Any] = field(default_factory=dict, compare=False, repr=False)
    # Where each name not left at config.py's value was set (a scenario file, "--set NAME",
    # "command line"), in the order they were set: errors found later name it.
    sources: Mapping[str, str] = field(default_factory=dict, compare=False, repr=False)

    def to_dict(self) -> dict:
        """Plain JSON-friendly dict of every field (tuples become lists)."""
        return {name: _plain(getattr(self, name)) for name in _FIELD_NAMES}

    def replace(self, **changes) -> "Config":
        """A new validated config with some fields changed (same rules as overrides)."""
        return apply_overrides(self, changes, where=None)


def _plain(value):
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


_FIELD_NAMES = [f.name for f in dataclasses.fields(Config) if f.name not in ("extras", "sources")]

# Expected kind of each field, used to check overrides.
_INT_FIELDS = {"robots", "seed", "record_every", "sparse_above"}
_FLOAT_FIELDS = {
    "radius", "max_speed", "sensing_range", "avoidance_distance", "target_tolerance",
    "dt", "max_time", "speed_multiplier", "speed_multiplier_min",
    "weight_safe_wandering", "weight_following", "weight_aggregation",
    "weight_dispersion", "weight_homing", "waypoint_reach",
    "completion_fraction", "target_region_radius", "grid_resolution", "planner_margin",
    "pf_influence", "pf_repulsion_gain", "pf_stall_time",
}
_STR_FIELDS = {"robot_profile", "speed_mode", "strategy", "completion", "neighbourhood",
               "controller"}
_POINT_FIELDS = {"target"}
_BOX_FIELDS = {"arena", "start_region"}
_POINTS_FIELDS = {"route"}
# Fields that must be strictly positive / may be zero.
_POSITIVE = {
    "robots", "radius", "max_speed", "sensing_range", "avoidance_distance",
    "target_tolerance", "dt", "max_time", "speed_multiplier",
    "waypoint_reach", "completion_fraction", "target_region_radius", "record_every",
    "grid_resolution", "pf_influence", "pf_stall_time",
}
_NON_NEGATIVE = {
    "seed", "speed_multiplier_min", "sparse_above", "weight_safe_wandering", "weight_following",
    "weight_aggregation", "weight_dispersion", "weight_homing", "planner_margin",
    "pf_repulsion_gain",
}
# Names a strategy or another module may add later without changing this file's
# schema: they are kept in ``extras`` (still checked to be known by someone).
_EXTRA_FIELDS: set[str] = set()


def register_extra(name: str) -> None:
    """Let another module accept an extra config key (lower case) in ``extras``."""
    _EXTRA_FIELDS.add(name.lower())


def scaled_overrides(robots: int, density: float | None = None) -> dict:
    """Overrides for the default scenario grown to start ``robots`` at ``density``.

    The layout (arena, obstacles, start region, route landmarks, target) scales by
    one factor k, chosen so that the start region holds ``density`` robots per square
    metre (default: as densely as the default scenario's ROBOTS, 30 in 12.8 m^2, so
    k = sqrt(robots / ROBOTS)), never below 1 (the default 10 m arena). 10,000 robots
    get a 183 m x 183 m arena. The robots, their sensing range and speed do not grow,
    so the task stays the same task only if the rest follows:

    * the route's legs get a clear line (:func:`_scaled_route`): a short leg lets a
      robot slide round the small obstacle it crosses (the default route's leg across
      O3), but grown with the arena the obstacle is many sensing ranges across;
    * every start position senses a landmark, as in the default scenario: where the
      route leaves part of the grown start region out of range, a sweep of landmarks
      across it replaces the route's points there (:func:`_scaled_route`);
    * the target tolerance and region grow by k, as the flock does (its packed size
      grows with sqrt(robots)): with 0.5 m, 300 robots packed round the target never
      put their centroid within it;
    * the time cap grows by k, as the distances do.

    A sparser start (``density=1``: one robot per m^2) is the same task too, with a
    bigger layout and a longer sweep, so it takes longer.
    Use: ``load_config(overrides=scaled_overrides(10000))``.
    """
    xmin, xmax, ymin, ymax = ARENA
    sx0, sx1, sy0, sy1 = START_REGION
    start_area = (sx1 - sx0) * (sy1 - sy0)
    if density is None:
        density = ROBOTS / start_area
    if robots < 1 or not density > 0:
        raise ConfigError(f"scaled_overrides: need robots >= 1 and density > 0, "
                          f"got {robots}, {density}")
    k = max(1.0, math.sqrt(robots / (density * start_area)))

    def sx(x):
        return xmin + (x - xmin) * k

    def sy(y):
        return ymin + (y - ymin) * k

    obstacles = [[[sx(x), sy(y)] for x, y in ob] for ob in _obstacles(OBSTACLES, "OBSTACLES")]
    arena = (xmin, sx(xmax), ymin, sy(ymax))
    target = (sx(TARGET[0]), sy(TARGET[1]))
    return {
        "robots": robots,
        "arena": list(arena),
        "obstacles": obstacles,
        "start_region": [sx(sx0), sx(sx1), sy(sy0), sy(sy1)],
        "route": _scaled_route([(sx(x), sy(y)) for x, y in ROUTE], target, obstacles, arena,
                               (sx(sx0), sx(sx1), sy(sy0), sy(sy1)), (sx(xmax) - xmin) / 100.0),
        "target": list(target),
        "target_tolerance": TARGET_TOLERANCE * k,
        "target_region_radius": TARGET_REGION_RADIUS * k,
        "max_time": MAX_TIME * k,
    }


def _scaled_route(route, target, obstacles, arena, start_region, resolution: float) -> list:
    """The grown route: every point and leg kept RADIUS + AVOIDANCE_DISTANCE from the
    obstacles and walls, consecutive points at most 0.85 x SENSING_RANGE apart, so a
    robot at one landmark senses the next in a clear line (see
    :func:`navigation.clear_route`; grid cells of ``resolution`` metres).

    In the default scenario every start position senses the first landmark. Where the
    grown route's points leave part of the start region out of 0.9 x SENSING_RANGE, the
    route's points in the start region give way to a sweep of it
    (:func:`navigation.sweep`), so no robot starts sensing neither a landmark nor a
    robot that moves off.
    """
    import numpy as np

    from navigation import clear_route, sweep, uncovered
    from obstacles import ObstacleSet

    obstacles = ObstacleSet.from_vertices(obstacles)
    reach, gap = 0.9 * SENSING_RANGE, 0.85 * SENSING_RANGE
    points = np.array(list(route) + [target])

    def cleared(points):
        return clear_route(points, obstacles, arena, RADIUS + AVOIDANCE_DISTANCE, gap,
                           resolution)

    route_points = cleared(points)
    if len(uncovered(route_points, start_region, reach)):
        x0, x1, y0, y1 = start_region
        inside = (points[:, 0] >= x0) & (points[:, 0] <= x1) & (points[:, 1] >= y0) & (
            points[:, 1] <= y1)
        rest = points[~inside]
        route_points = cleared(np.vstack([sweep(start_region, rest[0], reach, gap), rest]))
    return route_points[:-1].tolist()       # the target is the route's last point: drop it


def default_config() -> Config:
    """The frozen config built from this module's constants, validated."""
    module = sys.modules[__name__]
    values = {name: getattr(module, name.upper()) for name in _FIELD_NAMES}
    values = {k: _coerce(k, v, "config.py") for k, v in values.items()}
    cfg = Config(**values)
    validate(cfg, where="config.py")
    return cfg


def _at(where) -> str:
    """The 'where: ' that starts an error message, or nothing."""
    return "" if where is None else f"{where}: "


def _shown(text) -> str:
    """``text`` as an error message may show it: on one line (control characters
    escaped, as repr does)."""
    text = str(text)
    return text if text.isprintable() else repr(text)[1:-1]


def suggest(value, choices) -> str:
    """`` (did you mean 'X'?)`` for the one of ``choices`` nearest to ``value``, or ''.

    Case, surrounding blanks and '-' against '_' are ignored when comparing, so
    ``potential-field`` suggests ``potential_field``. Every "unknown name" message
    of the project uses this one helper.
    """
    def normal(text):
        return str(text).strip().lower().replace("-", "_")

    by_normal = {normal(c): c for c in choices}
    close = difflib.get_close_matches(normal(value), list(by_normal), n=1, cutoff=0.6)
    return f" (did you mean {by_normal[close[0]]!r}?)" if close else ""


def _unknown(what: str, value, choices) -> str:
    """``unknown <what> 'x' (did you mean 'y'?); choose one of a, b, c``."""
    return (f"unknown {what} {value!r}{suggest(value, choices)}; choose one of "
            f"{', '.join(choices)}")


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


# No value a scenario needs comes near this magnitude (metres, seconds, weights), and
# squares and products of values below it stay far from float overflow, so checks and
# geometry on accepted values never overflow.
MAX_MAGNITUDE = 1e9


def _finite(v) -> bool:
    """A number of magnitude at most MAX_MAGNITUDE (ints too big for a float too)."""
    try:
        return _is_number(v) and abs(float(v)) <= MAX_MAGNITUDE
    except OverflowError:
        return False


def _coerce(name: str, value, where: str):
    """Check one value's type and return it in the field's canonical form."""
    label = f"{_at(where)}{name}"
    if name in _INT_FIELDS:
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if not isinstance(value, int) or isinstance(value, bool):
            raise ConfigError(f"{label}: expected an integer, got {value!r}")
        return value
    if name in _FLOAT_FIELDS:
        if not _is_number(value):
            raise ConfigError(f"{label}: expected a number, got {value!r}")
        if not _finite(value):
            raise ConfigError(f"{label}: expected a finite number of magnitude at most "
                              f"{MAX_MAGNITUDE:g}, got {value!r}")
        return float(value)
    if name in _STR_FIELDS:
        if not isinstance(value, str):
            raise ConfigError(f"{label}: expected a string, got {value!r}")
        return value
    if name in _POINT_FIELDS:
        return _point(value, label)
    if name in _BOX_FIELDS:
        box = _numbers(value, 4, label, "(xmin, xmax, ymin, ymax)")
        return box
    if name in _POINTS_FIELDS:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{label}: expected a list of (x, y) points, got {value!r}")
        return tuple(_point(p, f"{label}[{i}]") for i, p in enumerate(value))
    if name == "obstacles":
        return _obstacles(value, label)
    if name == "moving_obstacles":
        return _moving(value, label)
    if name == "plugins":
        if isinstance(value, str) or not isinstance(value, (list, tuple)) or not all(
                isinstance(v, str) for v in value):
            raise ConfigError(f"{label}: expected a list of .py file paths, got {value!r}")
        return tuple(value)
    return value


MOVING_RULES = ("bounce", "jump")
_MOVING_KEYS = ("index", "rule", "velocity", "period")


def _moving(value, label):
    """Moving-obstacle entries in canonical form: dicts with index, rule, velocity, period."""
    if isinstance(value, Mapping) or not isinstance(value, (list, tuple)):
        raise ConfigError(f"{label}: expected a list of tables, got {value!r}")
    out = []
    for i, entry in enumerate(value):
        where = f"{label}[{i}]"
        if not isinstance(entry, Mapping):
            raise ConfigError(f"{_at(where)}expected a table like {{index = 0, rule = 'bounce', "
                              f"velocity = [0.05, 0.0]}}, got {entry!r}")
        unknown = sorted(set(entry) - set(_MOVING_KEYS))
        if unknown:
            raise ConfigError(f"{_at(where)}unknown key(s) "
                              f"{', '.join(repr(k) + suggest(k, _MOVING_KEYS) for k in unknown)}")
        index = entry.get("index")
        if not isinstance(index, int) or isinstance(index, bool) or index < 0:
            raise ConfigError(f"{_at(where)}index: expected an obstacle index >= 0, got {index!r}")
        rule = entry.get("rule")
        if rule not in MOVING_RULES:
            raise ConfigError(f"{_at(where)}rule: expected one of {', '.join(MOVING_RULES)}, "
                              f"got {rule!r}{suggest(rule, MOVING_RULES)}")
        item = {"index": index, "rule": rule}
        if rule == "bounce":
            item["velocity"] = _point(entry.get("velocity"), f"{_at(where)}velocity")
        else:
            period = entry.get("period")
            if not _finite(period) or period <= 0:
                raise ConfigError(f"{_at(where)}period: expected a number of seconds > 0 of "
                                  f"magnitude at most {MAX_MAGNITUDE:g}, got {period!r}")
            item["period"] = float(period)
        out.append(item)
    return tuple(out)


def _numbers(value, count, label, shape):
    if not isinstance(value, (list, tuple)) or len(value) != count:
        raise ConfigError(f"{label}: expected {shape}, got {value!r}")
    if not all(_finite(v) for v in value):
        raise ConfigError(f"{label}: expected finite numbers {shape} of magnitude at most "
                          f"{MAX_MAGNITUDE:g}, got {value!r}")
    return tuple(float(v) for v in value)


def _point(value, label):
    return _numbers(value, 2, label, "(x, y)")


def _obstacles(value, label):
    """Obstacles in canonical form: each a tuple of (x, y) vertex tuples."""
    if isinstance(value, Mapping) or not isinstance(value, (list, tuple)):
        raise ConfigError(f"{label}: expected a list of obstacles, got {value!r}")
    out = []
    for i, ob in enumerate(value):
        where = f"{label}[{i}]"
        if isinstance(ob, Mapping):
            ob = _obstacle_from_table(ob, where)
        if not isinstance(ob, (list, tuple)) or len(ob) == 0:
            raise ConfigError(f"{_at(where)}expected a rectangle (x, y, width, height) "
                              f"or a list of (x, y) vertices, got {ob!r}")
        if all(_is_number(v) for v in ob):
            x, y, w, h = _numbers(ob, 4, where, "(x, y, width, height)")
            if w <= 0 or h <= 0:
                raise ConfigError(f"{_at(where)}rectangle width and height must be > 0, "
                                  f"got {w} x {h}")
            out.append(((x, y), (x + w, y), (x + w, y + h), (x, y + h)))
        else:
            out.append(tuple(_point(p, f"{where} vertex {j}") for j, p in enumerate(ob)))
    return tuple(out)


_OBSTACLE_TABLE_KEYS = ("rect", "polygon")


def _obstacle_from_table(ob: Mapping, where: str):
    """Scenario files may write ``{rect = [x, y, w, h]}`` or ``{polygon = [[x, y], ...]}``."""
    keys = list(ob)
    if len(keys) == 1 and keys[0] in _OBSTACLE_TABLE_KEYS:
        return ob[keys[0]]
    hint = suggest(keys[0], _OBSTACLE_TABLE_KEYS) if len(keys) == 1 else ""
    raise ConfigError(f"{_at(where)}an obstacle table needs exactly one key, 'rect' or "
                      f"'polygon', got {sorted(keys)}{hint}")


def _problems(cfg: Config):
    """Each thing wrong with ``cfg``, in a fixed order: (the names involved, message).

    A generator, so a caller that stops at the first problem runs no later check: the
    arithmetic of a later check only ever sees values the earlier ones accepted.
    """
    for name in _FIELD_NAMES:
        value = getattr(cfg, name)
        if name in _POSITIVE and value <= 0:
            yield (name,), f"{name}: must be > 0, got {value!r}"
        if name in _NON_NEGATIVE and value < 0:
            yield (name,), f"{name}: must be >= 0, got {value!r}"
    from controllers import CONTROLLERS

    choices = (("robot_profile", "profile", tuple(PROFILES)), ("speed_mode", "mode", SPEED_MODES),
               ("completion", "rule", COMPLETIONS), ("neighbourhood", "kind", NEIGHBOURHOODS),
               ("controller", "controller", CONTROLLERS.names()))
    for name, what, allowed in choices:
        if getattr(cfg, name) not in allowed:
            yield (name,), f"{name}: {_unknown(what, getattr(cfg, name), allowed)}"
    if cfg.speed_multiplier > 1:
        yield ("speed_multiplier",), (f"speed_multiplier: must be in (0, 1], "
                                      f"got {cfg.speed_multiplier}")
    if cfg.speed_mode == "random" and cfg.speed_multiplier_min > cfg.speed_multiplier:
        yield (("speed_multiplier_min", "speed_multiplier", "speed_mode"),
               f"speed_multiplier_min: must be <= speed_multiplier ({cfg.speed_multiplier}), "
               f"got {cfg.speed_multiplier_min}")
    if cfg.completion_fraction > 1:
        yield ("completion_fraction",), (f"completion_fraction: must be in (0, 1], "
                                         f"got {cfg.completion_fraction}")
    for name in ("arena", "start_region"):
        xmin, xmax, ymin, ymax = getattr(cfg, name)
        if not (xmin < xmax and ymin < ymax):
            yield (name,), (f"{name}: need xmin < xmax and ymin < ymax, "
                            f"got {getattr(cfg, name)}")
    indices = [m["index"] for m in cfg.moving_obstacles]
    for i, m in enumerate(cfg.moving_obstacles):
        if m["index"] >= len(cfg.obstacles):
            yield (("moving_obstacles", "obstacles"),
                   f"moving_obstacles[{i}]: index: no obstacle {m['index']} (there are "
                   f"{len(cfg.obstacles)})")
        if m["rule"] == "jump" and m["period"] / cfg.dt > MAX_STEPS:
            yield (("moving_obstacles", "dt"),
                   f"moving_obstacles[{i}]: period: {m['period']:g} s at dt {cfg.dt:g} s is "
                   f"{m['period'] / cfg.dt:.3g} steps, more than the {MAX_STEPS:.0e} a run may "
                   f"take")
    if len(set(indices)) != len(indices):
        yield ("moving_obstacles",), "moving_obstacles: an obstacle is listed twice"
    if cfg.sensing_range < cfg.avoidance_distance:
        yield (("sensing_range", "avoidance_distance"),
               f"sensing_range: must be at least the avoidance distance "
               f"{cfg.avoidance_distance:g} m (a robot only avoids what it senses), "
               f"got {cfg.sensing_range:g}")
    if cfg.max_time / cfg.dt > MAX_STEPS:
        yield (("max_time", "dt"),
               f"max_time: {cfg.max_time:g} s at dt {cfg.dt:g} s is "
               f"{cfg.max_time / cfg.dt:.3g} steps, more than the {MAX_STEPS:.0e} a run may take")
    if cfg.avoidance_distance <= 2 * cfg.radius:
        yield (("avoidance_distance", "radius", "robot_profile"),
               f"avoidance_distance: must exceed the robot diameter {2 * cfg.radius:g} m, "
               f"got {cfg.avoidance_distance:g}")
    # A step shorter than the radius means no robot can hop across an obstacle
    # boundary between two safety checks, however thin the obstacle.
    step_length = cfg.max_speed * cfg.dt
    speed = ("dt", "max_speed", "radius", "robot_profile")
    if step_length >= cfg.radius:
        yield speed, (f"dt: a step at max speed moves {step_length:.3g} m, not less than the "
                      f"robot radius {cfg.radius:g} m; use dt < {cfg.radius / cfg.max_speed:.3g} s")
    # One step at full speed must stay well inside the avoidance margin, or the
    # avoidance behaviours cannot react before the safety check has to stop a robot.
    margin = cfg.avoidance_distance - 2 * cfg.radius
    if step_length > 0.25 * margin:
        yield speed + ("avoidance_distance",), (
            f"dt: a step at max speed moves {step_length:.3g} m, more than a quarter of the "
            f"avoidance margin {margin:.3g} m; use dt <= {0.25 * margin / cfg.max_speed:.3g} s")


def _source(cfg: Config, names, where):
    """Where the last set of ``names`` was set (cfg.sources), else ``where``."""
    order = list(cfg.sources)
    named = [n for n in names if n in cfg.sources]
    return cfg.sources[max(named, key=order.index)] if named else where


def validate(cfg: Config, where: str | None = "config") -> None:
    """Check ranges, choices and how values fit together; raise :class:`ConfigError` for
    the first problem, starting with where the value at fault was set.

    That is the source (``cfg.sources``) of whichever name the problem involves was set
    last, or ``where`` when none was set by an override.
    """
    for names, message in _problems(cfg):
        raise ConfigError(f"{_at(_source(cfg, names, where))}{message}")


def _lookup(name: str, where: str) -> str:
    key = name.strip().lower().replace("-", "_")
    if key in _FIELD_NAMES or key in _EXTRA_FIELDS:
        return key
    from behaviors import BEHAVIOURS        # a plugin's behaviour brings its weight

    weights = [f"weight_{n}" for n in BEHAVIOURS.names()]
    if key in weights:
        return key
    known = _FIELD_NAMES + sorted(_EXTRA_FIELDS) + [w for w in weights if w not in _FIELD_NAMES]
    raise ConfigError(f"{_at(where)}unknown config name {name!r}{suggest(name, known)}")


def _lookup_plain(name) -> str:
    return str(name).strip().lower().replace("-", "_")


def apply_overrides(cfg: Config, overrides: Mapping[str, Any],
                    where: str | None = "overrides") -> Config:
    """A new validated config with ``overrides`` applied (names in any case).

    ``where`` starts every error message (a file name, an option); None for none.

    Setting ``robot_profile`` first sets radius and max speed from the profile; an
    explicit ``radius`` or ``max_speed`` in the same overrides wins.
    """
    new = _apply(cfg, overrides, where)
    validate(new, where=where)
    return new


def _weight(key: str, value, where: str | None) -> float:
    """A plugin behaviour's weight: a finite number >= 0."""
    label = f"{_at(where)}{key}"
    if not _is_number(value) or not _finite(value):
        raise ConfigError(f"{label}: expected a finite number, got {value!r}")
    if value < 0:
        raise ConfigError(f"{label}: must be >= 0, got {value!r}")
    return float(value)


def _apply(cfg: Config, overrides: Mapping[str, Any], where: str | None) -> Config:
    """``cfg`` with ``overrides`` applied, each value's type checked, not yet validated
    as a whole; ``where`` becomes the source of every name set (None: no source)."""
    keyed, given = {}, {}
    for name, value in overrides.items():
        if _lookup_plain(name) == "plugins":
            # Loaded first, so the names they register are known to the other keys.
            import plugins

            paths = _coerce("plugins", value, where)
            plugins.load_plugins(plugins.plugin_path(p) for p in paths)
    for name, value in overrides.items():
        key = _lookup(name, where)
        if key in keyed:
            raise ConfigError(f"{_at(where)}{given[key]!r} and {name!r} set the same constant "
                              f"{key}; keep one")
        keyed[key], given[key] = value, name
    changes: dict = {}
    extras = dict(cfg.extras)
    if "robot_profile" in keyed:
        profile = keyed["robot_profile"]
        if not isinstance(profile, str) or profile not in PROFILES:
            raise ConfigError(f"{_at(where)}robot_profile: "
                              f"{_unknown('profile', profile, tuple(PROFILES))}")
        changes.update(PROFILES[profile])
    for key, value in keyed.items():
        if key.startswith("weight_") and key not in _FIELD_NAMES:
            extras[key] = _weight(key, value, where)
        elif key in _EXTRA_FIELDS and key not in _FIELD_NAMES:
            extras[key] = value
        else:
            changes[key] = _coerce(key, value, where)
    if "plugins" in changes:
        import plugins

        changes["plugins"] = tuple(plugins.plugin_path(p) for p in changes["plugins"])
    sources = dict(cfg.sources)
    for key in list(changes) + [k for k in keyed if k not in changes]:
        sources.pop(key, None)                 # re-set names move to the end
        if where is not None:
            sources[key] = where
    return dataclasses.replace(cfg, **changes, extras=extras, sources=sources)


@contextlib.contextmanager
def naming_sources(cfg: Config):
    """Within the block, a :class:`ConfigError` whose message starts with a config name
    (``obstacles[1]: overlaps ...``) gets where that name was set put in front
    (``my.toml: obstacles[1]: overlaps ...``), as errors found while loading have.

    For checks that run after loading (building the world, the strategy); nested
    blocks name the source once. Names left at config.py's value get nothing.
    """
    try:
        yield
    except ConfigError as exc:
        message = str(exc)
        name = re.match(r"[A-Za-z_]*", message).group(0).lower()
        source = cfg.sources.get(name)
        if source is not None and not getattr(exc, "source_named", False):
            exc.args = (f"{source}: {message}",)
        exc.source_named = True
        raise


MAX_SCENARIO_BYTES = 16 * 2 ** 20    # a scenario is a short text file; anything bigger is not one


def show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """``warnings.showwarning`` for the command lines: one ``warning: ...`` line on
    stderr, not Python's source path and code line."""
    print(f"warning: {_shown(message)}", file=sys.stderr)


def set_name(assignment: str) -> str:
    """The constant a ``NAME=VALUE`` assignment sets, as config names it (lower case)."""
    return assignment.split("=", 1)[0].strip().lower().replace("-", "_")


def parse_set(assignment: str) -> tuple[str, Any]:
    """Parse one ``NAME=VALUE`` from the command line; VALUE is read as TOML, else text.

    Python's tuple notation, as config.py and the README write points (``(8, 2)``,
    ``((1, 1, 2, 2),)``), is read as the TOML arrays it stands for (numbers only: a
    value with quotes or without a comma is left as it is). A line break is refused:
    TOML would read ``robots=3\\nseed=77`` as two assignments and keep only the first.
    """
    if "\n" in assignment or "\r" in assignment:
        raise ConfigError(f"--set {_shown(assignment)}: a line break in NAME=VALUE; give "
                          f"each constant its own --set")
    if "=" not in assignment:
        raise ConfigError(f"--set {_shown(assignment)}: expected NAME=VALUE")
    name, text = assignment.split("=", 1)
    name = name.strip()
    if not name:
        raise ConfigError(f"--set {_shown(assignment)}: missing NAME before '='")
    text = text.strip()
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        value = text
        if (text.startswith("(") and text.endswith(")") and "," in text
                and not any(q in text for q in "\"'")):
            try:
                value = tomllib.loads("v = " + text.replace("(", "[").replace(")", "]"))["v"]
            except tomllib.TOMLDecodeError:
                pass
    return name, value


# --------------------------------------------------------------------------------------
# Output files: checked before a run, written whole or not at all
# --------------------------------------------------------------------------------------
def check_writable(path, what: str = "file", error=ConfigError) -> None:
    """Raise ``error`` naming ``path`` unless a file can be created there.

    Cheap; the command lines call it before simulating, so a typo in an output
    path costs nothing.
    """
    import os

    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.exists(directory):
        raise error(f"{path}: cannot write the {what}: directory {directory} does not exist")
    if not os.path.isdir(directory):
        raise error(f"{path}: cannot write the {what}: {directory} is not a directory")
    if not os.access(directory, os.W_OK):
        raise error(f"{path}: cannot write the {what}: directory {directory} is not writable")
    if os.path.isdir(path):
        raise error(f"{path}: cannot write the {what}: it is a directory")


@contextlib.contextmanager
def sigterm_as_interrupt():
    """Within the block, SIGTERM (``kill PID``) raises KeyboardInterrupt, so a command
    stops as cleanly as on Ctrl-C: no half-written output."""
    import signal

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def check_png(path, what: str = "image", error=ConfigError) -> None:
    """Raise ``error`` naming ``path`` unless it ends in .png and can be created."""
    import os

    ext = os.path.splitext(os.fspath(path))[1].lower()
    if ext != ".png":
        shown = f"'{ext}'" if ext else "(no extension)"
        raise error(f"{path}: unsupported {what} format {shown}; the file name must end "
                    f"in .png")
    check_writable(path, what, error)


def atomic_write(path, write, what: str = "file", error=ConfigError) -> None:
    """Write through ``write(tmp_path)`` to a temporary name, then rename into place.

    A crash, Ctrl-C or error leaves no half-written file under ``path``. OS errors
    become ``error`` with a one-line message naming the path.
    """
    import os

    path = os.fspath(path)
    check_writable(path, what, error)
    directory = os.path.dirname(os.path.abspath(path))
    base, ext = os.path.splitext(os.path.basename(path))
    tmp = os.path.join(directory, f".{base}.partial-{os.getpid()}{ext}")
    try:
        write(tmp)
        os.replace(tmp, path)
    except OSError as exc:
        raise error(f"{path}: cannot write the {what}: {exc.strerror or exc}") from None
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def load_config(scenario=None, sets=(), overrides: Mapping[str, Any] | None = None,
                plugins=()) -> Config:
    """Defaults from this module, then a scenario file, then ``--plugin`` files, then
    ``--set`` pairs, then overrides.

    Parameters
    ----------
    scenario : path or None
        TOML scenario file.
    sets : iterable of str
        ``NAME=VALUE`` strings as given to ``--set``.
    overrides : mapping or None
        Final overrides (for example from dedicated command-line options).
    plugins : iterable of paths
        Plugin files (``--plugin``), loaded before anything else is read and added
        to the config's ``plugins``.
    """
    import plugins as plugin_files

    extra = [plugin_files.plugin_path(p) for p in plugins]
    plugin_files.load_plugins(extra)
    cfg = default_config()
    if scenario is not None:
        import scenario_io

        values = scenario_io.read_scenario(scenario)
        for key in [k for k in values if _lookup_plain(k) == "plugins"]:
            folder = os.path.dirname(os.path.abspath(scenario))
            if isinstance(values[key], (list, tuple)):
                values[key] = [os.path.join(folder, p) if isinstance(p, str) and p
                               and not os.path.isabs(p) else p for p in values[key]]
        cfg = _apply(cfg, values, _shown(scenario))
    if extra:
        cfg = _apply(cfg, {"plugins": list(cfg.plugins) + extra}, "--plugin")
    for assignment in sets:
        name, value = parse_set(assignment)
        cfg = _apply(cfg, {name: value}, f"--set {name}")
    if overrides:
        cfg = _apply(cfg, overrides, "command line")
    # Checked once, on the final values, so the order of the overrides does not matter;
    # an error names where the value at fault was set.
    validate(cfg, where="config.py")
    return cfg
