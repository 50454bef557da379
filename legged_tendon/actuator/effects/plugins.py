"""User effects from Python files: an actuator file's ``effect_modules`` and ``$LEGGED_TENDON_EFFECTS``.

An effect written in one file (``@register_effect class TorqueDrift(Effect): ...``) becomes part of the
library when that file is imported. Two ways to get it imported everywhere the model is used (the
simulator, the workbench, worker processes):

* the actuator file names it: ``effect_modules = ["torque_drift.py"]`` (top level, paths relative to the
  actuator file; a workbench export of a model with user effects writes this line), or
* the environment names it: ``LEGGED_TENDON_EFFECTS=/path/a.py:/path/b.py`` (``os.pathsep``-separated;
  read when the effect library is imported), for command-line runs on logs before any file names it.

Each file is imported once per process (by its resolved path); a file that fails to import raises
EffectError naming it.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
from collections.abc import Iterable
from pathlib import Path

from legged_tendon.actuator.effects.base import Effect, EffectError

ENV_VAR = "LEGGED_TENDON_EFFECTS"
_LOADED: dict[Path, str] = {}   # resolved file -> module name


def load_effect_modules(paths: Iterable[str | Path], where: str = "") -> list[str]:
    """Import each effect file once (registering its effects); returns the module names. EffectError names a
    missing file or one whose import fails."""
    out = []
    prefix = f"{where}: " if where else ""
    for p in paths:
        path = Path(p).expanduser().resolve()
        if path in _LOADED:
            out.append(_LOADED[path])
            continue
        if not path.is_file():
            raise EffectError(f"{prefix}effect module {str(p)!r}: no such file")
        name = f"legged_tendon_user_effects.{path.stem}_{hashlib.sha1(str(path).encode()).hexdigest()[:8]}"
        spec = importlib.util.spec_from_file_location(name, path)
        if spec is None or spec.loader is None:
            raise EffectError(f"{prefix}effect module {str(path)!r}: not a Python file")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        try:
            spec.loader.exec_module(module)
        except EffectError as exc:
            del sys.modules[name]
            raise EffectError(f"{prefix}effect module {path}: {exc}") from None
        except Exception as exc:  # noqa: BLE001 - a user's file: name it and the error in one line
            del sys.modules[name]
            raise EffectError(f"{prefix}effect module {path}: import failed ({type(exc).__name__}: {exc})") from None
        _LOADED[path] = name
        out.append(name)
    return out


def load_from_env() -> list[str]:
    """Import the files named in ``$LEGGED_TENDON_EFFECTS`` (nothing if unset)."""
    raw = os.environ.get(ENV_VAR, "")
    paths = [p for p in raw.split(os.pathsep) if p.strip()]
    return load_effect_modules(paths, where=f"${ENV_VAR}") if paths else []


def module_file(effect: Effect) -> Path | None:
    """The file a user effect was loaded from (None for built-in effects and effects registered in code)."""
    mod = sys.modules.get(type(effect).__module__)
    if mod is None or not type(effect).__module__.startswith("legged_tendon_user_effects."):
        return None
    f = getattr(mod, "__file__", None)
    return Path(f).resolve() if f else None
