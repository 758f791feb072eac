"""Installed plugins: packages that declare an entry point in the group ``easypoly.plugins``.

An entry point names a module (importing it registers its metrics, matchers and motion models)
or a function without arguments (called once). They are loaded on the first config value that
names no registered metric, matcher or motion model, so configs of built-in names never load
them; see ``docs/extending.md``.
"""

from __future__ import annotations

import functools
from importlib.metadata import entry_points
from types import ModuleType

__all__ = ["GROUP", "load_plugins"]

GROUP = "easypoly.plugins"


@functools.cache
def load_plugins() -> tuple[str, ...]:
    """Load every installed ``easypoly.plugins`` entry point (once); returns their names."""
    names = []
    for point in entry_points(group=GROUP):
        target = point.load()
        if not isinstance(target, ModuleType):
            target()
        names.append(point.name)
    return tuple(names)
