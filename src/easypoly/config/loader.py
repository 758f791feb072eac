"""Loading presets and YAML files into a :class:`TrackerConfig`, and writing them back.

A config is built in layers, each overriding the previous one key by key (mappings merge,
everything else replaces):

1. the defaults of :mod:`easypoly.config.schema`;
2. the preset(s) or YAML file(s): ``load_config("easypoly")``, ``load_config("run.yaml")``, or
   several joined by ``+`` (``"fastpoly+easypoly_lm"``, ``"kitti+run.yaml"``);
3. dotted overrides: ``{"association.matcher": "greedy", "lifecycle.max_age.car": 30}``.

What a YAML file builds on (the commands' ``--config`` help says the same): the layers it
names under ``base`` (a preset name, a path relative to the file, or a list of them;
``base: none`` or ``base: []``: the schema defaults alone); without ``base``, the *default
preset* (``default_base``: ``easypoly``, or ``kitti`` for ``easypoly kitti track``), so that a
partial file changes only what it says. Exceptions: a bundled preset, a file that follows
another layer in a ``+`` chain (it goes on top of that layer), and a complete config (every
field set, as :func:`save_config` and ``tracks.config.yaml`` write it), which stands alone. An
empty file is an error.

Per-class values (:class:`~easypoly.config.schema.PerClass`): a mapping given over a bare
value keeps that value as the ``default`` of the classes it does not list, so
``lifecycle.max_age.pedestrian=10`` over ``max_age: 20`` means ``{default: 20, pedestrian:
10}``.

Presets (``src/easypoly/config/presets``): ``fastpoly`` (the Fast-Poly baseline, the paper's
"original state"), ``easypoly`` (the paper), ``easypoly_lm`` (the paper's life-cycle
adjustment alone, a layer for the ablation). The ablation OS -> +DTO -> +DMM -> +LM is::

    load_config("fastpoly")
    load_config("fastpoly", {"association.matcher": "dto"})
    load_config("fastpoly", {"association.matcher": "dto", "filter.dmm.enabled": True})
    load_config("fastpoly+easypoly_lm", {"association.matcher": "dto",
                                         "filter.dmm.enabled": True})   # == "easypoly"
"""

from __future__ import annotations

import os
import typing
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ValidationError

from easypoly.config.fields import DEFAULT_KEY, PerClass
from easypoly.config.schema import TrackerConfig
from easypoly.errors import InputError
from easypoly.io_utils import atomic_write_text

__all__ = [
    "DEFAULT_PRESET",
    "PRESET_DIR",
    "config_from_dict",
    "config_to_yaml",
    "expand_overrides",
    "load_config",
    "parse_overrides",
    "preset_names",
    "save_config",
]

PRESET_DIR = Path(__file__).resolve().parent / "presets"
#: the preset a YAML file without ``base`` extends, unless the caller names another
DEFAULT_PRESET = "easypoly"
_BASE_KEY = "base"
_NO_BASE = "none"


def preset_names() -> list[str]:
    """Names of the bundled presets."""
    return sorted(p.stem for p in PRESET_DIR.glob("*.yaml"))


def load_config(
    name_or_path: str | os.PathLike[str] = DEFAULT_PRESET,
    overrides: Mapping[str, Any] | None = None,
    *,
    default_base: str = DEFAULT_PRESET,
) -> TrackerConfig:
    """Build a config from preset names / YAML paths (joined by ``+``) and dotted overrides.

    ``default_base``: the preset that a YAML file without a ``base`` key extends (module
    docstring).

    Raises:
        InputError: unknown preset, unreadable, empty or invalid YAML, or a value that fails
            validation (the message names the key, e.g. ``association.stage1.thresold: unknown
            key``).
    """
    layers = _layers(name_or_path, (), None, below=False, default_base=default_base)
    data: dict[str, Any] = {}
    for _, layer in layers:
        data = _merge(data, layer)
    source = " + ".join(src for src, _ in layers)
    if overrides:
        for key, value in overrides.items():  # in order: a later key refines an earlier one
            data = _merge(data, expand_overrides({key: value}))
        source += " + overrides"
    return config_from_dict(data, source=source)


def config_from_dict(data: Mapping[str, Any], source: str = "<dict>") -> TrackerConfig:
    """Validate ``data`` (nested, as in YAML) merged over the schema defaults (a ``base`` key
    may only say ``none``: bases are resolved by :func:`load_config`)."""
    data = dict(data)
    if _BASE_KEY in data:
        if _bases(data.pop(_BASE_KEY), source):
            raise InputError(f"{source}: config_from_dict takes no 'base' (use load_config)")
    merged = _merge(TrackerConfig().to_dict(), data)
    try:
        return TrackerConfig.model_validate(merged)
    except ValidationError as exc:
        raise InputError(f"invalid config {source}:\n{_format_errors(exc)}") from None


def expand_overrides(overrides: Mapping[str, Any]) -> dict[str, Any]:
    """``{"a.b.c": v}`` -> ``{"a": {"b": {"c": v}}}`` (later keys win where paths collide)."""
    out: dict[str, Any] = {}
    for key, value in overrides.items():
        parts = str(key).split(".")
        if not all(parts):
            raise InputError(f"invalid override key {key!r}")
        nested: Any = value
        for part in reversed(parts):
            nested = {part: nested}
        out = _merge(out, nested)
    return out


def parse_overrides(items: Iterable[str]) -> dict[str, Any]:
    """Parse command-line overrides ``key=value``; the value is read as YAML (``3``, ``true``,
    ``[1, 2]``)."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise InputError(f"override {item!r} is not of the form key=value")
        try:
            out[key.strip()] = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise InputError(f"override {item!r}: value is not valid YAML ({exc})") from None
    return out


def config_to_yaml(config: TrackerConfig) -> str:
    """The fully resolved config as YAML text (reads back to an equal config)."""
    return yaml.safe_dump(config.to_dict(), sort_keys=False, default_flow_style=None)


def save_config(config: TrackerConfig, path: str | os.PathLike[str]) -> Path:
    """Write the resolved config as YAML to ``path`` atomically; return the path."""
    return atomic_write_text(path, config_to_yaml(config))


# ----------------------------------------------------------------------------- internals


def _merge(base: Any, over: Any, path: tuple[str, ...] = ()) -> Any:
    """``over`` on top of ``base``: mappings merge recursively, anything else replaces; on a
    per-class field a mapping over a bare value keeps it as the default (module docstring)."""
    if isinstance(over, Mapping) and not isinstance(base, Mapping) and base is not None:
        if path in _per_class_paths():
            base = {DEFAULT_KEY: base}
    if isinstance(base, Mapping) and isinstance(over, Mapping):
        out = dict(base)
        for key, value in over.items():
            out[key] = _merge(base[key], value, (*path, str(key))) if key in base else value
        return out
    return over


def _per_class_paths() -> frozenset[tuple[str, ...]]:
    """The key paths of the schema's per-class fields (``("lifecycle", "max_age")``, ...)."""
    global _PER_CLASS_PATHS
    if _PER_CLASS_PATHS is None:
        _PER_CLASS_PATHS = frozenset(_walk_per_class(TrackerConfig, ()))
    return _PER_CLASS_PATHS


_PER_CLASS_PATHS: frozenset[tuple[str, ...]] | None = None


def _walk_per_class(model: type[BaseModel], prefix: tuple[str, ...]):
    for name, info in model.model_fields.items():
        annotation = info.annotation
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            if issubclass(annotation, PerClass):
                yield (*prefix, name)
            else:
                yield from _walk_per_class(annotation, (*prefix, name))
        elif _mentions_per_class(annotation):
            yield (*prefix, name)


def _mentions_per_class(annotation: Any) -> bool:
    """Whether a type (a union, an ``Annotated``) has a PerClass alternative."""
    if isinstance(annotation, type):
        return issubclass(annotation, PerClass)
    return any(_mentions_per_class(arg) for arg in typing.get_args(annotation))


def _layers(
    spec: str | os.PathLike[str],
    seen: tuple[Path, ...],
    relative_to: Path | None,
    *,
    below: bool,
    default_base: str,
) -> list[tuple[str, dict[str, Any]]]:
    """The (source, data) layers that ``spec`` names, bases first; ``below``: whether layers
    come before it (then a file without ``base`` goes on top of them)."""
    out: list[tuple[str, dict[str, Any]]] = []
    if isinstance(spec, str) and "+" in spec and not Path(spec).exists():
        for part in spec.split("+"):
            below_part = below or bool(out)
            out.extend(
                _layers(
                    part.strip(), seen, relative_to, below=below_part, default_base=default_base
                )
            )
        return out
    path = _find(spec, relative_to)
    if path in seen:
        chain = " -> ".join(p.name for p in (*seen, path))
        raise InputError(f"config bases form a cycle: {chain}")
    data = _read_yaml(path)
    if _BASE_KEY in data:
        bases = _bases(data.pop(_BASE_KEY), str(path))
    elif path.parent == PRESET_DIR or below or _stands_alone(data, path):
        bases = []
    else:
        bases = [default_base]
    for base in bases:
        below_base = below or bool(out)
        out.extend(
            _layers(base, (*seen, path), path.parent, below=below_base, default_base=default_base)
        )
    name = path.stem if path.parent == PRESET_DIR else str(path)
    out.append((name, data))
    return out


def _bases(value: Any, where: str) -> list[str]:
    """The layers a ``base`` value names (``none`` / ``[]``: none)."""
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(b, str) and b.strip() for b in value):
        raise InputError(
            f"{where}: '{_BASE_KEY}' must be a preset name, a path or a list of them, or "
            f"'{_NO_BASE}' (the schema defaults alone), got {value!r}"
        )
    if _NO_BASE in value:
        if len(value) > 1:
            raise InputError(f"{where}: '{_BASE_KEY}: {_NO_BASE}' cannot be combined with layers")
        return []
    return value


def _stands_alone(data: dict[str, Any], path: Path) -> bool:
    """Whether a file without ``base`` is a complete config (every field set): then it needs
    no preset below it. A file that sets every section but not every field is an error: it
    looks like a saved config with fields missing, whose meaning would depend on the preset."""
    if not set(TrackerConfig.model_fields) <= set(data):
        return False
    missing = _missing_fields(data, TrackerConfig, "")
    if missing:
        shown = ", ".join(missing[:4]) + (
            f" and {len(missing) - 4} more" if len(missing) > 4 else ""
        )
        raise InputError(
            f"{path} sets every section, as a saved config does, but not {shown}: add "
            f"'{_BASE_KEY}: {_NO_BASE}' (the schema defaults for what is missing) or "
            f"'{_BASE_KEY}: {DEFAULT_PRESET}' (or another preset)"
        )
    return True


def _missing_fields(data: Any, model: type[BaseModel], prefix: str) -> list[str]:
    missing = []
    for name, info in model.model_fields.items():
        if not isinstance(data, Mapping) or name not in data:
            missing.append(prefix + name)
            continue
        annotation = info.annotation
        section = isinstance(annotation, type) and issubclass(annotation, BaseModel)
        if section and not issubclass(annotation, PerClass):
            missing += _missing_fields(data[name], annotation, f"{prefix}{name}.")
    return missing


def _find(spec: str | os.PathLike[str], relative_to: Path | None) -> Path:
    text = os.fspath(spec)
    looks_like_path = (
        isinstance(spec, os.PathLike) or text.endswith((".yaml", ".yml")) or (os.sep in text)
    )
    if looks_like_path:
        path = Path(text)
        if not path.is_absolute() and relative_to is not None:
            path = relative_to / path
        if not path.is_file():
            raise InputError(f"config file not found: {path}")
        return path.resolve()
    path = PRESET_DIR / f"{text}.yaml"
    if not path.is_file():
        raise InputError(
            f"unknown config preset {text!r}; presets: {', '.join(preset_names())} "
            "(or give a path to a YAML file)"
        )
    return path


def _read_yaml(path: Path) -> dict[str, Any]:
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise InputError(f"cannot read config {path}: {exc}") from None
    if data is None or data == {}:
        raise InputError(
            f"config {path} is empty (for a preset as it is, give its name or write "
            f"'{_BASE_KEY}: {DEFAULT_PRESET}')"
        )
    if not isinstance(data, dict):
        raise InputError(f"config {path} must be a mapping at the top level")
    return data


def _format_errors(exc: ValidationError) -> str:
    lines = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"] if not str(p).startswith("@")) or "(config)"
        msg = err["msg"]
        if err["type"] == "extra_forbidden":
            msg = f"unknown key {err['loc'][-1]!r}"
        lines.append(f"  {loc}: {msg}")
    return "\n".join(lines)
