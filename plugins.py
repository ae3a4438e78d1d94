"""User plugins: Python files that register behaviours, strategies or controllers.

A plugin is a plain ``.py`` file that imports a registry and registers entries::

    # my_rules.py
    from controllers import CONTROLLERS

    @CONTROLLERS.register("still", help="every robot stays where it is")
    def still(sensed, cfg, rng):
        return 0.0 * sensed.vel

It is loaded by ``--plugin my_rules.py`` (repeatable), by ``plugins = ["my_rules.py"]``
in a scenario file (relative to that file) or by ``PLUGINS`` in config.py. The
config records the plugins' absolute paths, and every process that builds a world
from it (a sweep's workers, a Dask cluster) loads them again, so a plugin's entries
exist wherever the config goes. A file is loaded once per process.

A plugin that cannot be loaded (missing, not Python, a syntax error, an exception
while it runs) is a :class:`PluginError`: one line naming the file and the line.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import traceback

import registry
from parameters import ConfigError


class PluginError(ConfigError):
    """A plugin file that cannot be loaded."""


_LOADED: dict[str, object] = {}


def plugin_path(path, base: str | None = None) -> str:
    """The absolute path of plugin ``path`` (relative to folder ``base`` if given)."""
    path = os.fspath(path)
    if not path:
        raise PluginError("plugin: the path is empty")
    if base is not None and not os.path.isabs(path):
        path = os.path.join(base, path)
    return os.path.realpath(path)


def load_plugin(path) -> object:
    """Run the plugin file at ``path`` once in this process; returns its module."""
    path = plugin_path(path)
    if path in _LOADED:
        return _LOADED[path]
    if not path.endswith(".py"):
        raise PluginError(f"{path}: a plugin must be a .py file")
    if not os.path.isfile(path):
        raise PluginError(f"{path}: no such plugin file")
    name = "flocking_plugin_" + hashlib.sha1(path.encode()).hexdigest()[:12]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        with registry.loading(path):
            spec.loader.exec_module(module)
    except SyntaxError as exc:
        del sys.modules[name]
        raise PluginError(f"{path}:{exc.lineno}: syntax error: {exc.msg}") from None
    except Exception as exc:  # noqa: BLE001 - any failure of user code is reported
        del sys.modules[name]
        line = None     # the plugin's last line in the traceback: where it failed
        for frame in traceback.extract_tb(exc.__traceback__):
            if os.path.realpath(frame.filename) == path:
                line = frame.lineno
        where = f"{path}:{line}" if line else path
        message = " ".join(str(exc).split()) or type(exc).__name__
        raise PluginError(f"{where}: {type(exc).__name__}: {message}") from None
    _LOADED[path] = module
    return module


def load_plugins(paths) -> None:
    """Load every plugin in ``paths`` (absolute, or relative to the working folder)."""
    for path in paths:
        load_plugin(path)
