"""Object class vocabulary shared by every stage: class names and the ids arrays carry.

Configuration is always keyed by class *name*; ids exist only so that arrays can carry the
class cheaply. The vocabulary starts with the built-in classes (:data:`BUILTIN_CLASSES`, whose
ids never change) and is open: a configuration whose ``classes`` names another class (an
Argoverse 2 or Waymo class, say) registers it when it is validated, and the tracker's builder
registers its config's classes again (a config that arrives pickled, in a worker, skips
validation). A new name takes the next free id; names are never removed, so an id, once given,
means one class for the rest of the process. A dataset reader of new classes calls
:func:`register_classes` (or loads its config first) and labels its boxes with
:func:`class_id`.
"""

from __future__ import annotations

import difflib
import logging
import threading
from collections.abc import Iterable, Mapping
from types import MappingProxyType

__all__ = [
    "BUILTIN_CLASSES",
    "CLASS_ID",
    "KITTI_CLASSES",
    "NUSCENES_TRACKING_CLASSES",
    "class_id",
    "class_name",
    "class_names",
    "register_classes",
]

#: The seven nuScenes tracking classes, in the devkit's (alphabetical) order.
NUSCENES_TRACKING_CLASSES: tuple[str, ...] = (
    "bicycle",
    "bus",
    "car",
    "motorcycle",
    "pedestrian",
    "trailer",
    "truck",
)

#: KITTI tracking classes as the tracker sees them.
KITTI_CLASSES: tuple[str, ...] = ("car", "pedestrian", "cyclist")

#: The classes known before any registration; their ids are their positions here.
BUILTIN_CLASSES: tuple[str, ...] = NUSCENES_TRACKING_CLASSES + ("cyclist",)

_names: list[str] = list(BUILTIN_CLASSES)
_ids: dict[str, int] = {name: i for i, name in enumerate(_names)}
_lock = threading.Lock()
log = logging.getLogger(__name__)

#: Read-only live view ``{class name: id}`` of the whole vocabulary (registrations included).
CLASS_ID: Mapping[str, int] = MappingProxyType(_ids)


def register_classes(names: Iterable[str]) -> None:
    """Add the names not yet known, in order, each with the next free id (idempotent).

    Each new name is logged, as a warning when it looks like a typo of a known one (a new
    class takes every per-class value's default, so a misspelt ``pedestrain`` would silently
    leave the pedestrians untracked)."""
    with _lock:
        for name in names:
            if not isinstance(name, str) or not name or name == "default":
                raise ValueError(f"invalid class name {name!r}: a non-empty string, not 'default'")
            if name in _ids:
                continue
            close = difflib.get_close_matches(name, _names, n=1, cutoff=0.8)
            _ids[name] = len(_names)
            _names.append(name)
            if close:
                log.warning("new class %r (id %d): did you mean %r?", name, _ids[name], close[0])
            else:
                log.info("new class %r (id %d)", name, _ids[name])


def class_names() -> tuple[str, ...]:
    """Every known class name; a class id is an index into this tuple."""
    return tuple(_names)


def class_id(name: str) -> int:
    """Return the id of class ``name``; raise ``KeyError`` naming the known classes otherwise."""
    try:
        return _ids[name]
    except KeyError:
        raise KeyError(
            f"unknown class {name!r}; known classes: {', '.join(_names)} (list a new class in "
            "the config's classes, or call easypoly.classes.register_classes)"
        ) from None


def class_name(cid: int) -> str:
    """The name of class id ``cid``; ``KeyError`` when no class has it."""
    if 0 <= cid < len(_names):
        return _names[cid]
    raise KeyError(f"no class has id {cid} (ids 0 to {len(_names) - 1})")
