"""legged_gym-style config classes, resolved into frozen, validated namespaces.

Configs are written as nested classes (``class env: num_envs = 4096``); a robot or task config is a
subclass that overrides a few values. ``resolve(cls, overrides)`` turns the class tree into a frozen
``Cfg`` (attribute access, no mutation) after checking that

* every key a subclass sets already exists in its base (catches typos such as ``num_env``), except in
  the open sections named in ``OPEN_SECTIONS`` (e.g. reward scales, whose names are checked against
  the environment's ``_reward_<name>`` methods instead), and new top-level sections that the class
  declares in ``extra_sections``;
* every override key (``"env.num_envs"``) names an existing entry;
* every value has the type of the schema root's default (an int stays an int: 2.0 becomes 2, 2.5 is
  rejected; an int given for a float becomes a float; bools, strings and tuples must match), numbers
  are finite, and open-section entries (reward scales, observation scales, gains) are finite numbers.
  A default of ``None`` accepts any value (numbers still finite).

The class attributes themselves are never modified.
"""

from __future__ import annotations

import copy
import inspect
import math
from typing import Any, Iterable, Mapping

OPEN_SECTIONS = ("rewards.scales", "observations.scales", "observations.noise", "control.stiffness", "control.damping")


class ConfigError(ValueError):
    """An invalid configuration (unknown key, wrong type, inconsistent values)."""


class Cfg:
    """A frozen nested namespace: ``cfg.env.num_envs``; convert with ``to_dict()``."""

    __slots__ = ("_data", "_path")

    def __init__(self, data: Mapping[str, Any], path: str = ""):
        object.__setattr__(self, "_path", path)
        object.__setattr__(self, "_data", {k: (Cfg(v, f"{path}{k}.") if isinstance(v, Mapping) else _freeze(v))
                                           for k, v in data.items()})

    def __getattr__(self, name: str) -> Any:
        try:
            return self._data[name]
        except KeyError:
            raise AttributeError(f"config has no entry {self._path}{name}") from None

    def __getitem__(self, name: str) -> Any:
        try:
            return self._data[name]
        except KeyError:
            raise KeyError(f"config has no entry {self._path}{name}") from None

    def __len__(self) -> int:
        return len(self._data)

    def __setattr__(self, name: str, value: Any) -> None:
        raise ConfigError(f"config is frozen: cannot set {self._path}{name} (use resolve(..., overrides=...))")

    def __contains__(self, name: str) -> bool:
        return name in self._data

    def __iter__(self):
        return iter(self._data)

    def items(self):
        return self._data.items()

    def get(self, name: str, default: Any = None) -> Any:
        return self._data.get(name, default)

    def to_dict(self) -> dict[str, Any]:
        """A deep, mutable copy as plain dicts/lists (for rsl_rl, logging and saving)."""
        return {k: (v.to_dict() if isinstance(v, Cfg) else _thaw(v)) for k, v in self._data.items()}

    def __repr__(self) -> str:
        return f"Cfg({self.to_dict()!r})"


def _freeze(v: Any) -> Any:
    if isinstance(v, list):
        return tuple(_freeze(x) for x in v)
    return v


def _thaw(v: Any) -> Any:
    if isinstance(v, tuple):
        return [_thaw(x) for x in v]
    return copy.deepcopy(v)


def _is_section(v: Any) -> bool:
    return inspect.isclass(v)


def class_to_dict(cls: type) -> dict[str, Any]:
    """Nested config class -> nested dict (inherited attributes included, dunders/callables skipped)."""
    out: dict[str, Any] = {}
    for name in dir(cls):
        if name.startswith("_") or name == "extra_sections":
            continue
        v = getattr(cls, name)
        if _is_section(v):
            out[name] = class_to_dict(v)
        elif not callable(v):
            out[name] = copy.deepcopy(v)
    return out


def _schema_root(cls: type) -> type:
    """The base-most config class of ``cls`` (the one that defines the schema)."""
    roots = [b for b in cls.__mro__ if b is not object and b.__name__ != "BaseConfig"]
    return roots[-1]


def _check_keys(data: Mapping[str, Any], schema: Mapping[str, Any], owner: str, path: str,
                extra: Iterable[str]) -> None:
    for key, v in data.items():
        p = f"{path}{key}"
        if p in OPEN_SECTIONS or path.rstrip(".") in OPEN_SECTIONS:
            continue
        if key not in schema:
            if path == "" and key in extra:
                continue
            raise ConfigError(f"{owner}: unknown config key {p!r} (not in {sorted(schema)})")
        if isinstance(v, Mapping) and isinstance(schema[key], Mapping):
            _check_keys(v, schema[key], owner, f"{p}.", ())


def check_schema(cls: type) -> None:
    """Every key of ``cls`` (own or inherited) must exist in its schema root, except open sections
    and the new top-level sections listed in ``cls.extra_sections``."""
    root = _schema_root(cls)
    if root is cls:
        return
    _check_keys(class_to_dict(cls), class_to_dict(root), cls.__qualname__, "", getattr(cls, "extra_sections", ()))


def _apply_override(data: dict[str, Any], key: str, value: Any) -> None:
    parts = key.split(".")
    node = data
    for i, p in enumerate(parts[:-1]):
        if p not in node or not isinstance(node[p], dict):
            raise ConfigError(f"override {key!r}: unknown section {'.'.join(parts[:i + 1])!r}")
        node = node[p]
    leaf = parts[-1]
    section = ".".join(parts[:-1])
    if leaf not in node and section not in OPEN_SECTIONS:
        raise ConfigError(f"override {key!r}: unknown key (known in {section or 'top level'}: {sorted(node)})")
    node[leaf] = copy.deepcopy(value)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _kind(v: Any) -> str:
    return "a bool" if isinstance(v, bool) else "an integer" if isinstance(v, int) else "a number" if \
        isinstance(v, float) else "a string" if isinstance(v, str) else "a list" if isinstance(v, (list, tuple)) \
        else type(v).__name__


def _check_value(path: str, v: Any, ref: Any) -> Any:
    """``v`` checked (and int/float-normalised) against the default ``ref``; ConfigError names the key."""
    if _is_number(v) and not math.isfinite(v):
        raise ConfigError(f"{path}: expected a finite value, got {v!r}")
    if ref is None:
        if isinstance(v, (list, tuple)):
            return [_check_value(f"{path}[{i}]", x, None) for i, x in enumerate(v)]
        return v
    if isinstance(ref, bool):
        if not isinstance(v, bool):
            raise ConfigError(f"{path}: expected a bool (True/False), got {_kind(v)} {v!r}")
        return v
    if isinstance(ref, int):
        if isinstance(v, float) and v.is_integer():
            return int(v)
        if not _is_number(v) or not isinstance(v, int):
            raise ConfigError(f"{path}: expected an integer, got {_kind(v)} {v!r}")
        return v
    if isinstance(ref, float):
        if not _is_number(v):
            raise ConfigError(f"{path}: expected a number, got {_kind(v)} {v!r}")
        return float(v)
    if isinstance(ref, str):
        if ref == "auto" and isinstance(v, bool):  # a tri-state option: True, False or "auto"
            return v
        if not isinstance(v, str):
            raise ConfigError(f"{path}: expected a string, got {_kind(v)} {v!r}")
        return v
    if isinstance(ref, (list, tuple)):
        if not isinstance(v, (list, tuple)):
            raise ConfigError(f"{path}: expected a list, got {_kind(v)} {v!r}")
        kinds = {type(x) for x in ref}
        elem = ref[0] if len(kinds) == 1 and ref and not isinstance(ref[0], (list, tuple, dict)) else None
        if elem is not None and isinstance(elem, float):
            elem = 0.0
        return [_check_value(f"{path}[{i}]", x, elem) for i, x in enumerate(v)]
    return v


def _check_open(path: str, v: Any) -> Any:
    if isinstance(v, (list, tuple)):
        return [_check_open(f"{path}[{i}]", x) for i, x in enumerate(v)]
    if not _is_number(v) or not math.isfinite(v):
        raise ConfigError(f"{path}: expected a finite number, got {_kind(v)} {v!r}")
    return v


def _check_types(data: dict[str, Any], schema: Mapping[str, Any], path: str = "") -> None:
    for key, v in data.items():
        p = f"{path}{key}"
        section = path.rstrip(".")
        if isinstance(v, dict):
            _check_types(v, schema.get(key, {}) if isinstance(schema.get(key), Mapping) else {}, f"{p}.")
        elif section in OPEN_SECTIONS:
            data[key] = _check_open(p, v)
        elif key in schema:
            data[key] = _check_value(p, v, schema[key])
        else:
            data[key] = _check_value(p, v, None)


def resolve(cls: type, overrides: Mapping[str, Any] | Iterable[tuple[str, Any]] | None = None) -> Cfg:
    """Validate a config class tree and return it (with dotted-key overrides applied) frozen.

    ConfigError (a ValueError) names the first unknown key, wrong type or non-finite number."""
    check_schema(cls)
    data = class_to_dict(cls)
    items = overrides.items() if isinstance(overrides, Mapping) else (overrides or ())
    for key, value in items:
        _apply_override(data, key, value)
    _check_types(data, class_to_dict(_schema_root(cls)))
    return Cfg(data)


class BaseConfig:
    """Marker base of config classes; subclasses are never instantiated, only resolved."""

    extra_sections: tuple[str, ...] = ()
