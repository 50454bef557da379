"""The effect registry: the extension point for user effects.

    from legged_tendon.actuator.effects import Effect, Param, register_effect

    @register_effect
    class MotorCogging(Effect):
        name = "motor_cogging"
        stages = ("motor",)
        index = "motor"
        params = (Param("A_c", "N*m", 0.0, 5.0, 0.0, ((0.3, 1.0),)),)
        channels = ("tau_m", "tau_j", "enc_err")

        def apply(self, stage, sig, theta, joint, inputs):
            ...  # NumPy: change sig.u[:, :, joint] for the C rows of theta

        warp = {"motor": motor_cogging_wp}  # optional: a @wp.func per stage makes it simulatable

Registered effects take part in diagnosis, refit, generation and export like the built-in ones, and in
the simulator when they have Warp stages (docs/workbench.md, "Adding your own effect").
"""

from __future__ import annotations

import difflib
from typing import TypeVar

from legged_tendon.actuator.effects.base import Effect, EffectError

_REGISTRY: dict[str, Effect] = {}

E = TypeVar("E", bound=type)


def register_effect(cls: E, *, replace: bool = False) -> E:
    """Register an Effect subclass (usable as a decorator); EffectError if it is malformed or the name
    is taken (unless ``replace``). Returns the class unchanged."""
    if not isinstance(cls, type) or not issubclass(cls, Effect):
        raise EffectError(f"register_effect: expected an Effect subclass, got {cls!r}")
    cls.check_definition()
    if cls.name in _REGISTRY and not replace:
        raise EffectError(f"register_effect: an effect named {cls.name!r} is already registered "
                          "(pass replace=True to override it)")
    _REGISTRY[cls.name] = cls()
    return cls


def unregister_effect(name: str) -> None:
    """Remove a registered effect (for tests and notebooks); EffectError if unknown."""
    if name not in _REGISTRY:
        raise EffectError(f"unknown effect {name!r}")
    del _REGISTRY[name]


def get_effect(name: str) -> Effect:
    """The registered effect of that name; EffectError listing the known names otherwise."""
    try:
        return _REGISTRY[name]
    except KeyError:
        close = difflib.get_close_matches(str(name), list(_REGISTRY), n=1)
        hint = f"did you mean {close[0]!r}? " if close else ""
        raise EffectError(f"unknown effect {name!r} ({hint}known: {', '.join(sorted(_REGISTRY))})") from None


def effect_names() -> list[str]:
    """Names of all registered effects, in registration order."""
    return list(_REGISTRY)
