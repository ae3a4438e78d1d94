"""From ``config.py``'s constants to one checked, frozen :class:`Config`.

Every parameter is one entry in ``config.py``: ``NAME: "kind [range] | doc" = default``.
:data:`SCHEMA` reads those entries; from it follow the ``Config`` fields, the type
and range checks of every value (config.py, scenario files, ``--set``), the README's
parameter table (:func:`markdown_table`, ``python parameters.py``) and the error-case
table's generated cases (``tests/test_errors.py``). Checks that tie several values
together (:func:`_problems`) are written out below, one each.

A behaviour registered in ``behaviors.BEHAVIOURS`` without a ``WEIGHT_<NAME>`` entry
in config.py (a plugin's) still has its weight: ``weight_<name>`` is accepted like any
other name and kept in ``Config.extras``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import difflib
import math
import os
import re
import sys
from dataclasses import dataclass, field
from typing import Any, Mapping

import config

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised only on Python 3.10
    import tomli as tomllib


class ConfigError(ValueError):
    """A configuration value, name or scenario file is wrong; the message says where."""


# --------------------------------------------------------------------------------------
# The schema: one Parameter per annotated constant of config.py
# --------------------------------------------------------------------------------------
UNITS = ("m", "s", "m/s", "m/s^2", "rad/s", "rad/s^2", "1/s")      # kinds that are floats in that unit
NUMBER_KINDS = ("int", "seed", "float") + UNITS
# Kinds whose values are names: checked against these choices (None: checked by the
# module that uses the name, as navigation.make checks the strategy).
NAMED_KINDS = ("profile", "strategy", "controller")
SHAPED_KINDS = ("point", "box", "points", "numbers", "obstacles", "moving obstacles", "paths")


@dataclass(frozen=True)
class Parameter:
    """One config constant: its field name, kind, unit, range, doc and default."""

    name: str                 # lower case, as Config and scenario files name it
    kind: str                 # int, float, text, choice, point, box, points, ...
    unit: str = ""
    low: float | None = None  # the range: low < value (low_open) or low <= value
    low_open: bool = False
    high: float | None = None  # value <= high
    choices: tuple = ()       # for kind "choice"
    doc: str = ""
    default: Any = None

    @property
    def range_text(self) -> str:
        """The range as the spec and error messages write it: '> 0', 'in (0, 1]'."""
        if self.low is None:
            return ""
        if self.high is not None:
            return f"in {'(' if self.low_open else '['}{self.low:g}, {self.high:g}]"
        return f"{'>' if self.low_open else '>='} {self.low:g}"


_RANGE = re.compile(r"\s*(?:(>=|>)\s*(-?[\d.]+)"                       # > 0, >= 0
                    r"|in\s*([(\[])\s*(-?[\d.]+)\s*,\s*(-?[\d.]+)\s*\])\s*$")  # in (0, 1]


def parse_spec(name: str, spec: str, default) -> Parameter:
    """The Parameter a ``"kind [range] | doc"`` annotation declares."""
    if "|" not in spec:
        raise ConfigError(f"config.py: {name.upper()}: expected an annotation "
                          f"'kind [range] | doc', got {spec!r}")
    head, doc = (part.strip() for part in spec.split("|", 1))
    if head.startswith("one of "):
        choices = tuple(c.strip() for c in head[len("one of "):].split(","))
        return Parameter(name, "choice", choices=choices, doc=doc, default=default)
    kind, _, rest = head.partition(" ")
    if head in SHAPED_KINDS or head in NAMED_KINDS:
        return Parameter(name, head, unit="m" if head in ("point", "box", "points",
                                                          "obstacles") else "",
                         doc=doc, default=default)
    if kind not in NUMBER_KINDS:
        raise ConfigError(f"config.py: {name.upper()}: unknown kind {kind!r} in {spec!r}")
    low = high = None
    low_open = False
    if rest:
        match = _RANGE.match(rest)
        if match is None:
            raise ConfigError(f"config.py: {name.upper()}: unknown range {rest!r} in {spec!r}")
        if match.group(1):
            low, low_open = float(match.group(2)), match.group(1) == ">"
        else:
            low, low_open, high = float(match.group(4)), match.group(3) == "(", float(
                match.group(5))
    return Parameter(name, kind, unit=kind if kind in UNITS else "", low=low, low_open=low_open,
                     high=high, doc=doc, default=default)


SCHEMA: dict[str, Parameter] = {
    upper.lower(): parse_spec(upper.lower(), spec, getattr(config, upper))
    for upper, spec in config.__annotations__.items()
}
PROFILES = config.PROFILES
COMPLETIONS = SCHEMA["completion"].choices
_FIELD_NAMES = list(SCHEMA)

MAX_STEPS = 1e9   # steps one run may take (max_time / dt): a run always ends
# No value a scenario needs comes near this magnitude (metres, seconds, weights), and
# squares and products of values below it stay far from float overflow, so checks and
# geometry on accepted values never overflow.
MAX_MAGNITUDE = 1e9


# --------------------------------------------------------------------------------------
# The frozen config
# --------------------------------------------------------------------------------------
def _plain(value):
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def _to_dict(self) -> dict:
    """Plain JSON-friendly dict of every field (tuples become lists)."""
    return {name: _plain(getattr(self, name)) for name in _FIELD_NAMES}


def _replace(self, **changes) -> "Config":
    """A new validated config with some fields changed (same rules as overrides)."""
    return apply_overrides(self, changes, where=None)


_TYPES = {"int": int, "seed": int, "choice": str, "profile": str, "strategy": str,
          "controller": str}

Config = dataclasses.make_dataclass(
    "Config",
    [(p.name, _TYPES.get(p.kind, float if p.kind in NUMBER_KINDS else tuple))
     for p in SCHEMA.values()] + [
        # A plugin behaviour's weight_<name>.
        ("extras", Mapping[str, Any], field(default_factory=dict, compare=False, repr=False)),
        # Where each name not left at config.py's value was set (a scenario file,
        # "--set NAME", "command line"), in the order they were set: errors found later
        # name it.
        ("sources", Mapping[str, str], field(default_factory=dict, compare=False, repr=False)),
    ],
    frozen=True,
    namespace={"to_dict": _to_dict, "replace": _replace, "__module__": __name__},
)
Config.__doc__ = ("Every parameter of one scenario, frozen. Build with load_config. "
                  "Field names are the lower-case names of config.py's constants.")


def default_config() -> Config:
    """The frozen config built from config.py's constants, validated."""
    values = {name: _coerce(name, getattr(config, name.upper()), "config.py")
              for name in SCHEMA}
    cfg = Config(**values)
    validate(cfg, where="config.py")
    return cfg


# --------------------------------------------------------------------------------------
# Error messages
# --------------------------------------------------------------------------------------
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


# --------------------------------------------------------------------------------------
# One value: its kind
# --------------------------------------------------------------------------------------
def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _finite(v) -> bool:
    """A number of magnitude at most MAX_MAGNITUDE (ints too big for a float too)."""
    try:
        return _is_number(v) and abs(float(v)) <= MAX_MAGNITUDE
    except OverflowError:
        return False


def _coerce(name: str, value, where: str | None):
    """Check one value's kind and return it in the field's canonical form."""
    label = f"{_at(where)}{name}"
    kind = SCHEMA[name].kind
    if kind == "seed" and value == "time":
        # The paper's seed from the clock, recorded as the run's seed so it can be repeated.
        import time

        return time.time_ns() % 2 ** 32
    if kind in ("int", "seed"):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if not isinstance(value, int) or isinstance(value, bool):
            raise ConfigError(f"{label}: expected an integer, got {value!r}")
        return value
    if kind in NUMBER_KINDS:
        return _number(value, label)
    if kind == "choice" or kind in NAMED_KINDS:
        if not isinstance(value, str):
            raise ConfigError(f"{label}: expected a string, got {value!r}")
        return value
    return _SHAPED[kind](value, label)


def _number(value, label) -> float:
    if not _is_number(value):
        raise ConfigError(f"{label}: expected a number, got {value!r}")
    if not _finite(value):
        raise ConfigError(f"{label}: expected a finite number of magnitude at most "
                          f"{MAX_MAGNITUDE:g}, got {value!r}")
    return float(value)


def _numbers(value, count, label, shape):
    if not isinstance(value, (list, tuple)) or len(value) != count:
        raise ConfigError(f"{label}: expected {shape}, got {value!r}")
    if not all(_finite(v) for v in value):
        raise ConfigError(f"{label}: expected finite numbers {shape} of magnitude at most "
                          f"{MAX_MAGNITUDE:g}, got {value!r}")
    return tuple(float(v) for v in value)


def _point(value, label):
    return _numbers(value, 2, label, "(x, y)")


def _items(value, label, what):
    """``(label[i], item)`` for each item of the list (or tuple) ``value``; else ConfigError."""
    if not isinstance(value, (list, tuple)):
        raise ConfigError(f"{label}: expected a list of {what}, got {value!r}")
    return [(f"{label}[{i}]", item) for i, item in enumerate(value)]


MOVING_RULES = ("bounce", "jump")
_MOVING_KEYS = ("index", "rule", "velocity", "period")


def _moving(value, label):
    """Moving-obstacle entries in canonical form: dicts with index, rule, velocity, period."""
    out = []
    for where, entry in _items(value, label, "tables"):
        if not isinstance(entry, Mapping):
            raise ConfigError(f"{where}: expected a table like {{index = 0, rule = 'bounce', "
                              f"velocity = [0.05, 0.0]}}, got {entry!r}")
        unknown = sorted(set(entry) - set(_MOVING_KEYS))
        if unknown:
            raise ConfigError(f"{where}: unknown key(s) "
                              f"{', '.join(repr(k) + suggest(k, _MOVING_KEYS) for k in unknown)}")
        index = entry.get("index")
        if not isinstance(index, int) or isinstance(index, bool) or index < 0:
            raise ConfigError(f"{where}: index: expected an obstacle index >= 0, got {index!r}")
        rule = entry.get("rule")
        if rule not in MOVING_RULES:
            raise ConfigError(f"{where}: rule: expected one of {', '.join(MOVING_RULES)}, "
                              f"got {rule!r}{suggest(rule, MOVING_RULES)}")
        item = {"index": index, "rule": rule}
        if rule == "bounce":
            item["velocity"] = _point(entry.get("velocity"), f"{where}: velocity")
        else:
            period = entry.get("period")
            if not _finite(period) or period <= 0:
                raise ConfigError(f"{where}: period: expected a number of seconds > 0 of "
                                  f"magnitude at most {MAX_MAGNITUDE:g}, got {period!r}")
            item["period"] = float(period)
        out.append(item)
    return tuple(out)


_OBSTACLE_TABLE_KEYS = ("rect", "polygon")


def _obstacles(value, label):
    """Obstacles in canonical form: each a tuple of (x, y) vertex tuples."""
    out = []
    for where, ob in _items(value, label, "obstacles"):
        if isinstance(ob, Mapping):     # a scenario file's {rect = [...]} or {polygon = [...]}
            keys = list(ob)
            if len(keys) != 1 or keys[0] not in _OBSTACLE_TABLE_KEYS:
                hint = suggest(keys[0], _OBSTACLE_TABLE_KEYS) if len(keys) == 1 else ""
                raise ConfigError(f"{where}: an obstacle table needs exactly one key, 'rect' "
                                  f"or 'polygon', got {sorted(keys)}{hint}")
            ob = ob[keys[0]]
        if not isinstance(ob, (list, tuple)) or len(ob) == 0:
            raise ConfigError(f"{where}: expected a rectangle (x, y, width, height) "
                              f"or a list of (x, y) vertices, got {ob!r}")
        if all(_is_number(v) for v in ob):
            x, y, w, h = _numbers(ob, 4, where, "(x, y, width, height)")
            if w <= 0 or h <= 0:
                raise ConfigError(f"{where}: rectangle width and height must be > 0, "
                                  f"got {w} x {h}")
            out.append(((x, y), (x + w, y), (x + w, y + h), (x, y + h)))
        else:
            out.append(tuple(_point(p, f"{where} vertex {j}") for j, p in enumerate(ob)))
    return tuple(out)


def _positive(value, label):
    """A list of numbers > 0, as a tuple of floats."""
    out = []
    for where, v in _items(value, label, "numbers > 0"):
        v = _number(v, where)
        if v <= 0:
            raise ConfigError(f"{where}: must be > 0, got {v:g}")
        out.append(v)
    return tuple(out)


def _paths(value, label):
    if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
        raise ConfigError(f"{label}: expected a list of .py file paths, got {value!r}")
    return tuple(value)


_SHAPED = {     # kind -> function(value, label) returning the canonical value
    "point": _point,
    "box": lambda value, label: _numbers(value, 4, label, "(xmin, xmax, ymin, ymax)"),
    "points": lambda value, label: tuple(
        _point(p, where) for where, p in _items(value, label, "(x, y) points")),
    "numbers": _positive,
    "obstacles": _obstacles,
    "moving obstacles": _moving,
    "paths": _paths,
}


# --------------------------------------------------------------------------------------
# A whole config: ranges, choices and how values fit together
# --------------------------------------------------------------------------------------
def _choices(p: Parameter) -> tuple | None:
    """The names a parameter of a named kind may take, or None: checked elsewhere."""
    if p.kind == "choice":
        return p.choices
    if p.kind == "profile":
        return tuple(PROFILES)
    if p.kind == "controller":
        from controllers import CONTROLLERS

        return CONTROLLERS.names()
    return None


def _out_of_range(p: Parameter, value) -> bool:
    if p.low is None:
        return False
    below = value <= p.low if p.low_open else value < p.low
    return below or (p.high is not None and value > p.high)


def _periodic_problems(cfg: Config):
    """What a wrap-around arena cannot run: (names, message) each."""
    why = "boundary 'periodic' is for free flocking"
    if cfg.strategy != "none":
        yield (("boundary", "strategy"),
               f"strategy: {why} (a wrap-around arena has no way to a target): use "
               f"strategy 'none', got {cfg.strategy!r}")
    if cfg.sensor != "ideal":
        yield (("boundary", "sensor"),
               f"sensor: {why} with ideal sensing (rays do not wrap), got {cfg.sensor!r}")
    if cfg.moving_obstacles:
        yield (("boundary", "moving_obstacles"),
               "moving_obstacles: a wrap-around arena keeps its obstacles still")
    if cfg.neighbourhood == "sparse":
        yield (("boundary", "neighbourhood"),
               "neighbourhood: a wrap-around arena uses the dense neighbourhood, got 'sparse'")
    elif cfg.neighbourhood == "auto" and cfg.robots > cfg.sparse_above:
        yield (("boundary", "robots", "sparse_above"),
               f"robots: a wrap-around arena uses the dense neighbourhood, at most "
               f"sparse_above = {cfg.sparse_above} robots, got {cfg.robots}")
    xmin, xmax, ymin, ymax = cfg.arena
    side = min(xmax - xmin, ymax - ymin)
    if cfg.sensing_range > side / 2:
        yield (("boundary", "sensing_range", "arena"),
               f"sensing_range: in a wrap-around arena it must be at most half the "
               f"shorter side ({side / 2:g} m), so a robot senses each neighbour once; "
               f"got {cfg.sensing_range:g}")


def _problems(cfg: Config):
    """Each thing wrong with ``cfg``, in a fixed order: (the names involved, message).

    A generator, so a caller that stops at the first problem runs no later check: the
    arithmetic of a later check only ever sees values the earlier ones accepted.
    """
    for p in SCHEMA.values():
        value = getattr(cfg, p.name)
        if _out_of_range(p, value):
            yield (p.name,), f"{p.name}: must be {p.range_text}, got {value!r}"
        allowed = _choices(p)
        if allowed is not None and value not in allowed:
            yield (p.name,), f"{p.name}: {_unknown(p.name.replace('_', ' '), value, allowed)}"
    if cfg.speed_mode == "random" and cfg.speed_multiplier_min > cfg.speed_multiplier:
        yield (("speed_multiplier_min", "speed_multiplier", "speed_mode"),
               f"speed_multiplier_min: must be <= speed_multiplier ({cfg.speed_multiplier}), "
               f"got {cfg.speed_multiplier_min}")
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
    if cfg.landmark_strengths and len(cfg.landmark_strengths) != len(cfg.route) + 1:
        yield (("landmark_strengths", "route"),
               f"landmark_strengths: expected one strength per landmark, the "
               f"{len(cfg.route)} route points then the target ({len(cfg.route) + 1}), "
               f"got {len(cfg.landmark_strengths)}")
    if cfg.sensing_range < cfg.avoidance_distance:
        yield (("sensing_range", "avoidance_distance"),
               f"sensing_range: must be at least the avoidance distance "
               f"{cfg.avoidance_distance:g} m (a robot only avoids what it senses), "
               f"got {cfg.sensing_range:g}")
    if cfg.sensor == "lidar" and cfg.lidar_rate * cfg.dt > 1.0 + 1e-9:
        yield (("lidar_rate", "dt"),
               f"lidar_rate: {cfg.lidar_rate:g} scans per second is more than one a step "
               f"(1 / dt = {1 / cfg.dt:g})")
    if cfg.sensor == "lidar" and cfg.lidar_min_range >= cfg.sensing_range:
        yield (("lidar_min_range", "sensing_range"),
               f"lidar_min_range: must be below the sensing range {cfg.sensing_range:g} m, "
               f"got {cfg.lidar_min_range:g}")
    if cfg.boundary == "periodic":
        yield from _periodic_problems(cfg)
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


# --------------------------------------------------------------------------------------
# Overrides: scenario files, --set, the command line
# --------------------------------------------------------------------------------------
def _plain_name(name) -> str:
    return str(name).strip().lower().replace("-", "_")


def _lookup(name: str, where: str) -> str:
    """The field (or a plugin behaviour's weight) that ``name`` sets."""
    key = _plain_name(name)
    if key in SCHEMA:
        return key
    from behaviors import BEHAVIOURS        # a plugin's behaviour brings its weight

    weights = [f"weight_{n}" for n in BEHAVIOURS.names()]
    if key in weights:
        return key
    known = _FIELD_NAMES + [w for w in weights if w not in SCHEMA]
    raise ConfigError(f"{_at(where)}unknown config name {name!r}{suggest(name, known)}")


def apply_overrides(cfg: Config, overrides: Mapping[str, Any],
                    where: str | None = "overrides") -> Config:
    """A new validated config with ``overrides`` applied (names in any case).

    ``where`` starts every error message (a file name, an option); None for none.

    Setting ``robot_profile`` first sets radius and max speed from the profile; an
    explicit ``radius`` or ``max_speed`` in the same overrides wins.
    """
    import plugins

    new = _apply(cfg, overrides, where)
    # A config built in another process (a sweep's pool worker gets it pickled) names
    # plugins this process may not have loaded yet; their entries must exist before
    # its controller and strategy names are checked.
    plugins.load_plugins(new.plugins)
    validate(new, where=where)
    return new


def _apply(cfg: Config, overrides: Mapping[str, Any], where: str | None) -> Config:
    """``cfg`` with ``overrides`` applied, each value's type checked, not yet validated
    as a whole; ``where`` becomes the source of every name set (None: no source)."""
    import plugins

    for name, value in overrides.items():
        if _plain_name(name) == "plugins":
            # Loaded first, so the names they register are known to the other keys.
            plugins.load_plugins(plugins.plugin_path(p) for p in _coerce("plugins", value, where))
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
            raise ConfigError(f"{_at(where)}robot_profile: "
                              f"{_unknown('profile', profile, tuple(PROFILES))}")
        changes.update(PROFILES[profile])
    for key, value in keyed.items():
        if key in SCHEMA:
            changes[key] = _coerce(key, value, where)
        else:                                       # a plugin behaviour's weight
            extras[key] = _number(value, f"{_at(where)}{key}")
            if extras[key] < 0:
                raise ConfigError(f"{_at(where)}{key}: must be >= 0, got {value!r}")
    if "plugins" in changes:
        changes["plugins"] = tuple(plugins.plugin_path(p) for p in changes["plugins"])
    sources = dict(cfg.sources)
    for key in list(changes) + [k for k in keyed if k not in changes]:
        sources.pop(key, None)                 # re-set names move to the end
        if where is not None:
            sources[key] = where
    return dataclasses.replace(cfg, **changes, extras=extras, sources=sources)


def set_name(assignment: str) -> str:
    """The constant a ``NAME=VALUE`` assignment sets, as config names it (lower case)."""
    return _plain_name(assignment.split("=", 1)[0])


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


def load_config(scenario=None, sets=(), overrides: Mapping[str, Any] | None = None,
                plugins=()) -> Config:
    """Defaults from config.py, then a scenario file, then ``--plugin`` files, then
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
        for key in [k for k in values if _plain_name(k) == "plugins"]:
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


# --------------------------------------------------------------------------------------
# Scenarios derived from the defaults
# --------------------------------------------------------------------------------------
# The start region of the grown task: the default layout's upper-left quarter (a big
# swarm spread over a grown arena would be another task: most robots far from any
# landmark). experiments/scenarios/quarter_start.toml starts the default task there.
QUARTER_START = (0.4, 4.4, 6.4, 9.6)


def scaled_overrides(robots: int, density: float | None = None) -> dict:
    """Overrides for the default scenario grown to start ``robots`` at ``density``.

    The layout (arena, obstacles, start region, route landmarks, target) scales by
    one factor k, chosen so that the start region (the upper-left quarter,
    :data:`QUARTER_START`) holds ``density`` robots per square metre (default: as densely
    as the quarter start holds the default's ROBOTS, 30 in 12.8 m^2, so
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
    c = config
    xmin, xmax, ymin, ymax = c.ARENA
    sx0, sx1, sy0, sy1 = QUARTER_START
    start_area = (sx1 - sx0) * (sy1 - sy0)
    if density is None:
        density = c.ROBOTS / start_area
    if robots < 1 or not density > 0:
        raise ConfigError(f"scaled_overrides: need robots >= 1 and density > 0, "
                          f"got {robots}, {density}")
    k = max(1.0, math.sqrt(robots / (density * start_area)))

    def sx(x):
        return xmin + (x - xmin) * k

    def sy(y):
        return ymin + (y - ymin) * k

    obstacles = [[[sx(x), sy(y)] for x, y in ob] for ob in _obstacles(c.OBSTACLES, "OBSTACLES")]
    arena = (xmin, sx(xmax), ymin, sy(ymax))
    target = (sx(c.TARGET[0]), sy(c.TARGET[1]))
    return {
        "robots": robots,
        "arena": list(arena),
        "obstacles": obstacles,
        "start_region": [sx(sx0), sx(sx1), sy(sy0), sy(sy1)],
        "route": _scaled_route([(sx(x), sy(y)) for x, y in c.ROUTE], target, obstacles, arena,
                               (sx(sx0), sx(sx1), sy(sy0), sy(sy1)), (sx(xmax) - xmin) / 100.0),
        "target": list(target),
        "target_tolerance": c.TARGET_TOLERANCE * k,
        "target_region_radius": c.TARGET_REGION_RADIUS * k,
        "max_time": c.MAX_TIME * k,
    }


def _scaled_route(route, target, obstacles, arena, start_region, resolution: float) -> list:
    """The grown route: every point and leg kept RADIUS + AVOIDANCE_DISTANCE from the
    obstacles and walls, consecutive points at most 0.85 x the landmark range apart (where
    a strength-1 landmark is as faint as LANDMARK_THRESHOLD), so a
    robot at one landmark senses the next in a clear line (see
    :func:`navigation.clear_route`; grid cells of ``resolution`` metres).

    In the default scenario every start position senses the first landmark. Where the
    grown route's points leave part of the start region out of 0.9 x that range, the
    route's points in the start region give way to a sweep of it
    (:func:`navigation.sweep`), so no robot starts sensing neither a landmark nor a
    robot that moves off.
    """
    import numpy as np

    from navigation import clear_route, sweep, uncovered
    from obstacles import ObstacleSet

    obstacles = ObstacleSet.from_vertices(obstacles)
    sensed = math.sqrt(1.0 / config.LANDMARK_THRESHOLD)    # [m] a strength-1 landmark
    reach, gap = 0.9 * sensed, 0.85 * sensed
    points = np.array(list(route) + [target])

    def cleared(points):
        return clear_route(points, obstacles, arena, config.RADIUS + config.AVOIDANCE_DISTANCE,
                           gap, resolution)

    route_points = cleared(points)
    if len(uncovered(route_points, start_region, reach)):
        x0, x1, y0, y1 = start_region
        inside = (points[:, 0] >= x0) & (points[:, 0] <= x1) & (points[:, 1] >= y0) & (
            points[:, 1] <= y1)
        rest = points[~inside]
        route_points = cleared(np.vstack([sweep(start_region, rest[0], reach, gap), rest]))
    return route_points[:-1].tolist()       # the target is the route's last point: drop it


# --------------------------------------------------------------------------------------
# The README's parameter table
# --------------------------------------------------------------------------------------
def _shown_default(value) -> str:
    if isinstance(value, str):
        return f'`"{value}"`'
    if isinstance(value, tuple) and value and isinstance(value[0], (tuple, dict)):
        return f"{len(value)} entries"
    if isinstance(value, tuple):
        return "`()`" if not value else "`(" + ", ".join(f"{v:g}" for v in value) + ")`"
    return repr(value)


def markdown_table() -> str:
    """The README's parameter table: every config.py entry, then the weight of each
    registered behaviour that has none (one added in behaviors.py or a plugin)."""
    from behaviors import BEHAVIOURS

    rows = ["| constant | default | kind | meaning |", "|---|---|---|---|"]
    for p in SCHEMA.values():
        kind = " ".join(filter(None, (p.unit or p.kind, p.range_text)))
        if p.kind in SHAPED_KINDS and p.unit:
            kind = f"{p.kind} ({p.unit})"
        if p.kind == "choice":
            kind = "one of " + ", ".join(f"`{c}`" for c in p.choices)
        rows.append(f"| `{p.name.upper()}` | {_shown_default(p.default)} | {kind} | {p.doc} |")
    for entry in BEHAVIOURS.entries():
        if f"weight_{entry.name}" not in SCHEMA:
            rows.append(f"| `WEIGHT_{entry.name.upper()}` | {entry.meta['weight']:g} | "
                        f"float >= 0 | weight of {entry.help} |")
    return "\n".join(rows) + "\n"


if __name__ == "__main__":
    sys.stdout.write(markdown_table())
