"""Named things a user chooses from config: behaviours, strategies, controllers.

A :class:`Registry` maps a name to an entry (the function or class) with a one-line
help and metadata. Modules register their entries with a decorator; a plugin
(``--plugin FILE.py``) registers more the same way, and config, scenario files and
the command line then know them by name without further edits.

    CONTROLLERS = Registry("controller")

    @CONTROLLERS.register("paper", help="the paper's five weighted behaviours")
    def paper(sensed, cfg, rng): ...

    CONTROLLERS.get("paper")        # the function; an unknown name is a ConfigError
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from typing import Any, Callable

from parameters import ConfigError, suggest


class RegistryError(ConfigError):
    """An unknown name, or a name registered twice."""


@dataclass(frozen=True)
class Entry:
    """One registered thing: its name, the object, a one-line help and metadata."""

    name: str
    obj: Any
    help: str
    meta: dict = field(default_factory=dict)


_LOADING: list = []     # the plugin files being loaded now, innermost last


@contextlib.contextmanager
def loading(path: str):
    """Entries registered inside this block come from plugin file ``path``: their
    metadata records it as ``plugin`` (built-in entries have ``plugin`` None)."""
    _LOADING.append(path)
    try:
        yield
    finally:
        _LOADING.pop()


class Registry:
    """Entries of one kind (``kind`` names it in messages), in registration order."""

    def __init__(self, kind: str):
        self.kind = kind
        self._entries: dict[str, Entry] = {}

    def register(self, name: str, help: str, **meta) -> Callable:
        """Decorator registering ``obj`` as ``name`` with ``help`` and ``meta``."""
        def add(obj):
            self.add(name, obj, help, **meta)
            return obj
        return add

    def add(self, name: str, obj, help: str, **meta) -> None:
        if not isinstance(name, str) or not name.isidentifier() or name != name.lower():
            raise RegistryError(f"{self.kind} name {name!r}: must be a lower-case identifier")
        if name in self._entries and self._entries[name].obj is not obj:
            raise RegistryError(f"{self.kind} {name!r} is registered already")
        meta = {"plugin": _LOADING[-1] if _LOADING else None, **meta}
        self._entries[name] = Entry(name, obj, " ".join(str(help).split()), meta)

    def entry(self, name: str) -> Entry:
        try:
            return self._entries[name]
        except (KeyError, TypeError):
            raise RegistryError(f"unknown {self.kind} {name!r}{suggest(name, self._entries)}; "
                                f"choose one of {', '.join(self._entries)}") from None

    def get(self, name: str):
        return self.entry(name).obj

    def names(self) -> tuple:
        return tuple(self._entries)

    def entries(self) -> tuple:
        return tuple(self._entries.values())

    def __contains__(self, name) -> bool:
        return name in self._entries

    def help_text(self) -> str:
        """One line per entry: the name, padded, then its help."""
        width = max((len(n) for n in self._entries), default=0)
        return "\n".join(f"{e.name:<{width}}  {e.help}" for e in self._entries.values())
