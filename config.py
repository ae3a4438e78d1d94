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
import math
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
    extras: Mapping[str, Any] = field(default_factory=dict, compare=False, repr=False)

    def to_dict(self) -> dict:
        """Plain JSON-friendly dict of every field (tuples become lists)."""
        out = {}
        for f in dataclasses.fields(self):
            if f.name == "extras":
                continue
            out[f.name] = _plain(getattr(self, f.name))
        return out

    def replace(self, **changes) -> "Config":
        """A new validated config with some fields changed (same rules as overrides)."""
        return apply_overrides(self, changes, where=None)


def _plain(value):
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


_FIELD_NAMES = [f.name for f in dataclasses.fields(Config) if f.name != "extras"]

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
_STR_FIELDS = {"robot_profile", "speed_mode", "strategy", "completion", "neighbourhood"}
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


def scaled_overrides(robots: int, density: float = 1.0) -> dict:
    """Overrides for the default scenario grown to start ``robots`` at ``density``.

    Everything (arena, obstacles, start region, route, target) scales by one
    factor, chosen so that the start region holds ``density`` robots per square
    metre (never smaller than the default 10 m arena), so a big swarm has room
    and meets the same layout. With the default start region (12.8 m^2 of the
    100 m^2 arena), 10,000 robots at 1 per m^2 get a 280 m x 280 m arena.
    Use: ``load_config(overrides=scaled_overrides(10000))``.
    """
    if robots < 1 or not density > 0:
        raise ConfigError(f"scaled_overrides: need robots >= 1 and density > 0, "
                          f"got {robots}, {density}")
    xmin, xmax, ymin, ymax = ARENA
    sx0, sx1, sy0, sy1 = START_REGION
    start_area = (sx1 - sx0) * (sy1 - sy0)
    k = max(1.0, math.sqrt(robots / (density * start_area)))
    side = (xmax - xmin) * k

    def sx(x):
        return xmin + (x - xmin) * k

    def sy(y):
        return ymin + (y - ymin) * k

    obstacles = []
    for ob in _obstacles(OBSTACLES, "OBSTACLES"):
        obstacles.append([[sx(x), sy(y)] for x, y in ob])
    return {
        "robots": robots,
        "arena": [xmin, xmin + side, ymin, ymin + side],
        "obstacles": obstacles,
        "start_region": [sx(sx0), sx(sx1), sy(sy0), sy(sy1)],
        # The target is the route's last point: subdivide up to it, then drop it.
        "route": _subdivide([[sx(x), sy(y)] for x, y in ROUTE]
                            + [[sx(TARGET[0]), sy(TARGET[1])]], 0.85 * SENSING_RANGE)[:-1],
        "target": [sx(TARGET[0]), sy(TARGET[1])],
    }


def _subdivide(points, spacing: float) -> list:
    """Insert points so consecutive route points are at most ``spacing`` apart
    (landmarks of a scaled arena stay within sensing range of each other)."""
    out = [list(points[0])]
    for (x0, y0), (x1, y1) in zip(points[:-1], points[1:]):
        pieces = max(1, math.ceil(math.hypot(x1 - x0, y1 - y0) / spacing))
        out += [[x0 + (x1 - x0) * k / pieces, y0 + (y1 - y0) * k / pieces]
                for k in range(1, pieces + 1)]
    return out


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


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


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
        try:
            value = float(value)
        except OverflowError:
            raise ConfigError(f"{label}: number too large, got {value!r}") from None
        if not math.isfinite(value):
            raise ConfigError(f"{label}: expected a finite number, got {value!r}")
        return value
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
    return value


MOVING_RULES = ("bounce", "jump")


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
        unknown = set(entry) - {"index", "rule", "velocity", "period"}
        if unknown:
            raise ConfigError(f"{_at(where)}unknown key(s) {', '.join(sorted(unknown))}")
        index = entry.get("index")
        if not isinstance(index, int) or isinstance(index, bool) or index < 0:
            raise ConfigError(f"{_at(where)}index: expected an obstacle index >= 0, got {index!r}")
        rule = entry.get("rule")
        if rule not in MOVING_RULES:
            raise ConfigError(f"{_at(where)}rule: expected one of {', '.join(MOVING_RULES)}, "
                              f"got {rule!r}")
        item = {"index": index, "rule": rule}
        if rule == "bounce":
            item["velocity"] = _point(entry.get("velocity"), f"{_at(where)}velocity")
        else:
            period = entry.get("period")
            if not _is_number(period) or not math.isfinite(period) or period <= 0:
                raise ConfigError(f"{_at(where)}period: expected a number of seconds > 0, "
                                  f"got {period!r}")
            item["period"] = float(period)
        out.append(item)
    return tuple(out)


def _numbers(value, count, label, shape):
    if not isinstance(value, (list, tuple)) or len(value) != count:
        raise ConfigError(f"{label}: expected {shape}, got {value!r}")
    out = []
    for v in value:
        if not _is_number(v) or abs(v) > 1e300 or not math.isfinite(float(v)):
            raise ConfigError(f"{label}: expected finite numbers {shape}, got {value!r}")
        out.append(float(v))
    return tuple(out)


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


def _obstacle_from_table(ob: Mapping, where: str):
    """Scenario files may write ``{rect = [x, y, w, h]}`` or ``{polygon = [[x, y], ...]}``."""
    keys = set(ob)
    if keys == {"rect"}:
        return ob["rect"]
    if keys == {"polygon"}:
        return ob["polygon"]
    raise ConfigError(f"{_at(where)}an obstacle table needs exactly one key, 'rect' or "
                      f"'polygon', got {sorted(keys)}")


def validate(cfg: Config, where: str = "config") -> None:
    """Check ranges and choices; raise :class:`ConfigError` naming the first bad key."""
    for name in _POSITIVE:
        if getattr(cfg, name) <= 0:
            raise ConfigError(f"{_at(where)}{name}: must be > 0, got {getattr(cfg, name)!r}")
    for name in _NON_NEGATIVE:
        if getattr(cfg, name) < 0:
            raise ConfigError(f"{_at(where)}{name}: must be >= 0, got {getattr(cfg, name)!r}")
    if cfg.robot_profile not in PROFILES:
        raise ConfigError(f"{_at(where)}robot_profile: unknown profile {cfg.robot_profile!r}; "
                          f"choose one of {', '.join(PROFILES)}")
    if cfg.speed_mode not in SPEED_MODES:
        raise ConfigError(f"{_at(where)}speed_mode: unknown mode {cfg.speed_mode!r}; "
                          f"choose one of {', '.join(SPEED_MODES)}")
    if cfg.completion not in COMPLETIONS:
        raise ConfigError(f"{_at(where)}completion: unknown rule {cfg.completion!r}; "
                          f"choose one of {', '.join(COMPLETIONS)}")
    if cfg.neighbourhood not in NEIGHBOURHOODS:
        raise ConfigError(f"{_at(where)}neighbourhood: unknown kind {cfg.neighbourhood!r}; "
                          f"choose one of {', '.join(NEIGHBOURHOODS)}")
    if cfg.speed_multiplier > 1:
        raise ConfigError(f"{_at(where)}speed_multiplier: must be in (0, 1], "
                          f"got {cfg.speed_multiplier}")
    if cfg.speed_mode == "random" and cfg.speed_multiplier_min > cfg.speed_multiplier:
        raise ConfigError(f"{_at(where)}speed_multiplier_min: must be <= speed_multiplier "
                          f"({cfg.speed_multiplier}), got {cfg.speed_multiplier_min}")
    if cfg.completion_fraction > 1:
        raise ConfigError(f"{_at(where)}completion_fraction: must be in (0, 1], "
                          f"got {cfg.completion_fraction}")
    for name in ("arena", "start_region"):
        xmin, xmax, ymin, ymax = getattr(cfg, name)
        if not (xmin < xmax and ymin < ymax):
            raise ConfigError(f"{_at(where)}{name}: need xmin < xmax and ymin < ymax, "
                              f"got {getattr(cfg, name)}")
    indices = [m["index"] for m in cfg.moving_obstacles]
    for i, m in enumerate(cfg.moving_obstacles):
        if m["index"] >= len(cfg.obstacles):
            raise ConfigError(f"{_at(where)}moving_obstacles[{i}]: index: no obstacle "
                              f"{m['index']} (there are {len(cfg.obstacles)})")
    if len(set(indices)) != len(indices):
        raise ConfigError(f"{_at(where)}moving_obstacles: an obstacle is listed twice")
    if cfg.sensing_range < cfg.avoidance_distance:
        raise ConfigError(f"{_at(where)}sensing_range: must be at least the avoidance distance "
                          f"{cfg.avoidance_distance:g} m (a robot only avoids what it senses), "
                          f"got {cfg.sensing_range:g}")
    if cfg.max_time / cfg.dt > MAX_STEPS:
        raise ConfigError(f"{_at(where)}max_time: {cfg.max_time:g} s at dt {cfg.dt:g} s is "
                          f"{cfg.max_time / cfg.dt:.3g} steps, more than the {MAX_STEPS:.0e} a "
                          f"run may take")
    if cfg.avoidance_distance <= 2 * cfg.radius:
        raise ConfigError(f"{_at(where)}avoidance_distance: must exceed the robot diameter "
                          f"{2 * cfg.radius:g} m, got {cfg.avoidance_distance:g}")
    # A step shorter than the radius means no robot can hop across an obstacle
    # boundary between two safety checks, however thin the obstacle.
    step_length = cfg.max_speed * cfg.dt
    if step_length >= cfg.radius:
        raise ConfigError(f"{_at(where)}dt: a step at max speed moves {step_length:.3g} m, not "
                          f"less than the robot radius {cfg.radius:g} m; use dt < "
                          f"{cfg.radius / cfg.max_speed:.3g} s")
    # One step at full speed must stay well inside the avoidance margin, or the
    # avoidance behaviours cannot react before the safety check has to stop a robot.
    margin = cfg.avoidance_distance - 2 * cfg.radius
    if step_length > 0.25 * margin:
        raise ConfigError(f"{_at(where)}dt: a step at max speed moves {step_length:.3g} m, more "
                          f"than a quarter of the avoidance margin {margin:.3g} m; "
                          f"use dt <= {0.25 * margin / cfg.max_speed:.3g} s")


def _lookup(name: str, where: str) -> str:
    key = name.strip().lower().replace("-", "_")
    if key in _FIELD_NAMES or key in _EXTRA_FIELDS:
        return key
    raise ConfigError(f"{_at(where)}unknown config name {name!r}")


def apply_overrides(cfg: Config, overrides: Mapping[str, Any],
                    where: str | None = "overrides") -> Config:
    """A new validated config with ``overrides`` applied (names in any case).

    ``where`` starts every error message (a file name, an option); None for none.

    Setting ``robot_profile`` first sets radius and max speed from the profile; an
    explicit ``radius`` or ``max_speed`` in the same overrides wins.
    """
    keyed, given = {}, {}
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
            raise ConfigError(f"{_at(where)}robot_profile: unknown profile {profile!r}; "
                              f"choose one of {', '.join(PROFILES)}")
        changes.update(PROFILES[profile])
    for key, value in keyed.items():
        if key in _EXTRA_FIELDS and key not in _FIELD_NAMES:
            extras[key] = value
        else:
            changes[key] = _coerce(key, value, where)
    new = dataclasses.replace(cfg, **changes, extras=extras)
    validate(new, where=where)
    return new


def read_scenario(path) -> dict:
    """Parse a TOML scenario file into a dict of overrides (data only, never executed)."""
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read scenario file: {exc.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: scenario file is not UTF-8 text "
                          f"(byte {exc.start})") from None
    if not text.strip():
        raise ConfigError(f"{path}: scenario file is empty")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    # Allow one optional [scenario] table for readability; everything else is flat.
    # (a description may stand above it).
    if ("scenario" in data and isinstance(data["scenario"], Mapping)
            and set(data) <= {"scenario", "description"}):
        data = dict(data["scenario"])
    data.pop("description", None)
    return data


def show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """``warnings.showwarning`` for the command lines: one ``warning: ...`` line on
    stderr, not Python's source path and code line."""
    print(f"warning: {message}", file=sys.stderr)


def set_name(assignment: str) -> str:
    """The constant a ``NAME=VALUE`` assignment sets, as config names it (lower case)."""
    return assignment.split("=", 1)[0].strip().lower().replace("-", "_")


def parse_set(assignment: str) -> tuple[str, Any]:
    """Parse one ``NAME=VALUE`` from the command line; VALUE is read as TOML, else text.

    Python's tuple notation, as config.py and the README write points (``(8, 2)``,
    ``((1, 1, 2, 2),)``), is read as the TOML arrays it stands for (numbers only: a
    value with quotes or without a comma is left as it is).
    """
    if "=" not in assignment:
        raise ConfigError(f"--set {assignment}: expected NAME=VALUE")
    name, text = assignment.split("=", 1)
    name = name.strip()
    if not name:
        raise ConfigError(f"--set {assignment}: missing NAME before '='")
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


def load_config(scenario=None, sets=(), overrides: Mapping[str, Any] | None = None) -> Config:
    """Defaults from this module, then a scenario file, then ``--set`` pairs, then overrides.

    Parameters
    ----------
    scenario : path or None
        TOML scenario file.
    sets : iterable of str
        ``NAME=VALUE`` strings as given to ``--set``.
    overrides : mapping or None
        Final overrides (for example from dedicated command-line options).
    """
    cfg = default_config()
    if scenario is not None:
        cfg = apply_overrides(cfg, read_scenario(scenario), where=str(scenario))
    for assignment in sets:
        name, value = parse_set(assignment)
        cfg = apply_overrides(cfg, {name: value}, where=f"--set {name}")
    if overrides:
        cfg = apply_overrides(cfg, overrides, where="command line")
    return cfg
