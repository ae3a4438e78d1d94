"""Scenario files: read and write TOML scenarios.

A scenario file is a TOML text file of config constants, by their lower-case names
(``robots = 20``, ``obstacles = [{rect = [1, 2, 0.5, 0.5]}]``), either at the top
level or inside one ``[scenario]`` table, with an optional ``description`` beside
it. It is data only, never executed. :func:`read_scenario` reads one into a dict
of overrides; :func:`set_scenario_value` changes one key of a file (keeping its
comments) or creates it, which tomllib cannot do as it only reads.
"""

from __future__ import annotations

import itertools
import math
import os
import re
import stat

import numpy as np

from outputs import atomic_write
from parameters import ConfigError, _shown, tomllib

MAX_SCENARIO_BYTES = 16 * 2 ** 20    # a scenario is a short text file; anything bigger is not one

SCENARIO_TABLE = "scenario"


# --------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------
def _read_text(path) -> str:
    """The UTF-8 text of the scenario file ``path``, a regular file (a device or a pipe
    may never end) of at most MAX_SCENARIO_BYTES; ConfigError naming it otherwise."""
    label = _shown(path)
    try:
        info = os.stat(path)
        if stat.S_ISDIR(info.st_mode):
            raise ConfigError(f"{label}: cannot read scenario file: it is a directory")
        if not stat.S_ISREG(info.st_mode):
            raise ConfigError(f"{label}: cannot read scenario file: not a regular file (a "
                              f"device, pipe or socket; a scenario is a TOML text file)")
        if info.st_size > MAX_SCENARIO_BYTES:
            raise ConfigError(f"{label}: scenario file is {info.st_size} bytes, more than the "
                              f"{MAX_SCENARIO_BYTES} a scenario may have")
        with open(path, "rb") as fh:
            raw = fh.read(MAX_SCENARIO_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{label}: cannot read scenario file: {exc.strerror}") from None
    if len(raw) > MAX_SCENARIO_BYTES:                       # it grew after the stat
        raise ConfigError(f"{label}: scenario file is more than the {MAX_SCENARIO_BYTES} "
                          f"bytes a scenario may have")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{label}: scenario file is not UTF-8 text "
                          f"(byte {exc.start})") from None


def _parse(text: str, path) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{_shown(path)}: not valid TOML: {_shown(exc)}") from None


def _table(data: dict) -> str | None:
    """``SCENARIO_TABLE`` if the file's constants sit in that table (the file holds it
    and nothing else but a description), else None (top level)."""
    if (isinstance(data.get(SCENARIO_TABLE), dict)
            and set(data) <= {SCENARIO_TABLE, "description"}):
        return SCENARIO_TABLE
    return None


def read_scenario(path) -> dict:
    """The overrides of a TOML scenario file, {lower-case config name: value}, without
    the description; ConfigError naming the file when it cannot be read
    (:func:`_read_text`), is empty or is not valid TOML."""
    text = _read_text(path)
    if not text.strip():
        raise ConfigError(f"{_shown(path)}: scenario file is empty")
    data = _parse(text, path)
    if _table(data):
        data = dict(data[SCENARIO_TABLE])
    data.pop("description", None)
    return data


# --------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------
# A basic string's escapes: quote, backslash, \n, \t, other control characters as \uXXXX.
_ESCAPES = {c: f"\\u{c:04x}" for c in [*range(0x20), 0x7F]} | {
    ord('"'): '\\"', ord("\\"): "\\\\", ord("\n"): "\\n", ord("\t"): "\\t"}


def toml_value(value) -> str:
    """One TOML value: bool, int, float, str, list or (inline) table of those.

    >>> toml_value({"rect": [1, 2.5, 3, 4]})
    '{rect = [1, 2.5, 3, 4]}'
    """
    if isinstance(value, np.generic):           # before float: np.float64 is one, and its
        return toml_value(value.item())         # repr is "np.float64(...)" in numpy 2
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)                      # shortest text that reads back exactly
    if isinstance(value, str):
        return f'"{value.translate(_ESCAPES)}"'
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_key(k)} = {toml_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, (list, tuple, np.ndarray)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} {value!r} as TOML")


def _key(key: str) -> str:
    """A bare key where TOML allows one, else a quoted one."""
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else toml_value(str(key))


def _assignment(key: str, value, width: int = 88) -> str:
    """``key = value``; a long array is written one item per line."""
    line = f"{_key(key)} = {toml_value(value)}"
    if len(line) <= width or not isinstance(value, (list, tuple)) or not value:
        return line
    items = "".join(f"    {toml_value(v)},\n" for v in value)
    return f"{_key(key)} = [\n{items}]"


def toml_dumps(data: dict) -> str:
    """A TOML document for ``data``: plain keys first, then one ``[table]`` per sub-dict.

    Reads back with ``tomllib.loads`` as ``data`` (tuples become lists).
    """
    plain = {k: v for k, v in data.items() if not isinstance(v, dict)}
    tables = {k: v for k, v in data.items() if isinstance(v, dict)}
    lines = [_assignment(k, v) for k, v in plain.items()]
    for name, table in tables.items():
        if any(isinstance(v, dict) for v in table.values()):
            raise TypeError(f"{name}: nested tables are not supported by this writer")
        lines += ["", f"[{_key(name)}]"] + [_assignment(k, v) for k, v in table.items()]
    return "\n".join(lines) + "\n"


def _value_end(text: str, pos: int) -> int:
    """End offset of the TOML value starting at or after ``pos`` (brackets, strings, comments)."""
    depth, i, n = 0, pos, len(text)
    started = False
    while i < n:
        ch = text[i]
        if ch in "\"'":
            quote = ch
            i += 1
            while i < n and text[i] != quote:
                i += 2 if (quote == '"' and text[i] == "\\") else 1
        elif ch == "#":
            if depth == 0 and text[pos:i].strip():
                return pos + len(text[pos:i].rstrip())  # its comment stays
            while i < n and text[i] != "\n":
                i += 1
            continue
        elif ch in "[{":
            depth += 1
            started = True
        elif ch in "]}":
            depth -= 1
            if depth == 0:
                return i + 1
        elif ch == "\n" and depth == 0 and not started and text[pos:i].strip():
            return i
        i += 1
    return n


def replace_toml_key(text: str, key: str, value, table: str | None = None) -> str:
    """``text`` with the value of ``key`` (top level, or in ``[table]``) replaced.

    Comments and every other line stay as they are; a missing key is added at the
    end of its table (a top-level one before the first table).
    """
    lines = text.splitlines(keepends=True)
    offsets = [0, *itertools.accumulate(map(len, lines))]
    current = None                                   # the table the line belongs to
    section_end = None
    key_re = re.compile(rf"\s*{re.escape(key)}\s*=")
    for number, line in enumerate(lines):
        header = re.match(r"\s*\[\s*([^\]\s]+)\s*\]", line)
        if header and not line.lstrip().startswith("[["):
            if current == table and section_end is None:
                section_end = offsets[number]
            current = header.group(1)
            continue
        if current == table and key_re.match(line):
            start = offsets[number]
            equals = text.index("=", start) + 1
            end = _value_end(text, equals)
            return text[:start] + _assignment(key, value) + text[end:]
    if section_end is None:
        section_end = len(text)
    head = text[:section_end]
    if head and not head.endswith("\n"):
        head += "\n"
    return head + _assignment(key, value) + "\n" + text[section_end:]


def set_scenario_value(path, key: str, value, description: str | None = None) -> bool:
    """Set ``key`` to ``value`` in the scenario file ``path``, or create the file.

    An existing file keeps its other keys and its comments: only the ``key``
    assignment is rewritten (in ``[scenario]`` if its constants are there). If that
    edit does not read back as intended, the file is rewritten whole from its data,
    without comments; returns True then. A new file gets ``description`` (if given)
    and ``key``. Written atomically; ConfigError naming the file when it cannot be
    read or written.
    """
    if os.path.exists(path):
        text = _read_text(path)
        data = _parse(text, path) if text.strip() else {}
        table = _table(data)
        read_back = tomllib.loads(f"v = {toml_value(value)}")["v"]   # tuples become lists
        expected = dict(data)
        if table:
            expected[table] = dict(data[table], **{key: read_back})
        else:
            expected[key] = read_back
        try:
            new_text = replace_toml_key(text, key, value, table)
            whole = tomllib.loads(new_text) != expected
        except (tomllib.TOMLDecodeError, ValueError):
            whole = True
        if whole:
            new_text = toml_dumps(expected)
    else:
        whole = False
        new_text = toml_dumps(({} if description is None else {"description": description})
                              | {key: value})

    def write(tmp):
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(new_text)

    atomic_write(path, write, "scenario file")
    return whole
