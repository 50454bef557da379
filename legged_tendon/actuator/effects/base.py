"""Building blocks of the effect library: parameters, the Effect base class and added instances.

An effect is a composable piece of the actuator chain. It acts at one or more *stages* of the chain
on one joint (or motor) column, has named parameters with physical bounds and a *null value* at which
it leaves the chain unchanged exactly, and has one definition per backend:

* NumPy (``apply``, float64): the workbench's chain (:mod:`legged_tendon.actuator.numpy_chain`) over a
  whole log, for many candidate parameter sets at once (every signal carries a leading candidate
  axis C);
* Warp (``warp``, one ``@wp.func`` per stage): the simulator's fused chain kernel
  (:mod:`legged_tendon.actuator.warp_chain`), one chain step at a time, per env, with the effect's
  state (``state_size`` floats per env, e.g. a delay line) carried between steps.

An effect without Warp stages can be fitted by the workbench but not simulated; the simulator says so.

Stages, in chain order (the chain's nominal operations sit between them)::

    command       commanded motor torque u (N*m, motor side), before the controller's clip
    motor         u after the clip, before the (1 - lambda) attenuation
    transmission  joint torque tau_j = A tau_m (N*m, joint side) right after the torque map
    joint         tau_j at the joint (friction)
    sensor        the joint-torque sensor reading of tau_j
    encoder       motor-encoder error enc = theta_m - A^T q (rad, motor side)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from legged_tendon.actuator.modes import SIGN_VELOCITY

if TYPE_CHECKING:  # pragma: no cover
    from legged_tendon.actuator.numpy_chain import ChainInputs, Signals

STAGES = ("command", "motor", "transmission", "joint", "sensor", "encoder")

def smooth_sign(v: np.ndarray) -> np.ndarray:
    """tanh(v / SIGN_VELOCITY): the regularised sign used by the friction-like effects."""
    return np.tanh(np.asarray(v) / SIGN_VELOCITY)
INDEX_KINDS = ("joint", "motor")
SCREENS = ("score", "profile")


class EffectError(ValueError):
    """A malformed effect definition, an unknown effect name or bad effect parameters."""


@dataclass(frozen=True)
class Param:
    """One effect parameter.

    Attributes:
        name: identifier (used in files and on the command line).
        unit: SI unit string ("1" = dimensionless).
        lower, upper: physical bounds (the fit never leaves them).
        null: the value at which the effect vanishes (with the other parameters at theirs).
        gen: intervals the hidden-effect generator draws from (values that are physically plausible
            and large enough to be seen above a realistic noise floor); one interval is picked at
            random, then a uniform value inside it.
        nuisance: not identified at the null (e.g. a Stribeck velocity when the Stribeck force is
            zero); the screening test profiles over a grid of it.
        doc: one-line meaning.
        discrete: an integer-valued design parameter (e.g. the cogging periods per motor revolution): its
            bounds and null are integers, every parameter vector holds it rounded to an integer, the
            screening test profiles over every integer in its bounds (with ``nuisance``: a periodogram of
            the residual), and the fit holds it at the chosen value (no interval; the effect's ``apply``
            must use it as an integer).
    """

    name: str
    unit: str
    lower: float
    upper: float
    null: float
    gen: tuple[tuple[float, float], ...]
    nuisance: bool = False
    doc: str = ""
    discrete: bool = False

    def __post_init__(self) -> None:
        where = f"parameter {self.name!r}"
        if not self.name.isidentifier():
            raise EffectError(f"{where}: name must be an identifier")
        vals = (self.lower, self.upper, self.null)
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in vals):
            raise EffectError(f"{where}: lower, upper and null must be finite numbers, got {vals}")
        if not self.lower <= self.null <= self.upper or not self.lower < self.upper:
            raise EffectError(f"{where}: need lower <= null <= upper and lower < upper, got {vals}")
        if not self.gen:
            raise EffectError(f"{where}: gen must list at least one interval")
        for lo, hi in self.gen:
            if not self.lower <= lo <= hi <= self.upper:
                raise EffectError(f"{where}: gen interval {(lo, hi)} outside the bounds {(self.lower, self.upper)}")
            if self.discrete and math.floor(hi) < math.ceil(lo):
                raise EffectError(f"{where}: discrete, but gen interval {(lo, hi)} holds no integer")
        if self.discrete and not all(float(v).is_integer() for v in vals):
            raise EffectError(f"{where}: discrete, so lower, upper and null must be integers, got {vals}")

    def grid(self) -> np.ndarray:
        """Every admissible value of a discrete parameter (the integers in its bounds)."""
        if not self.discrete:
            raise EffectError(f"parameter {self.name!r} is not discrete")
        return np.arange(self.lower, self.upper + 1.0)

    @property
    def scale(self) -> float:
        """Typical magnitude of a departure from the null (for step sizes and normalisation)."""
        return max(max(abs(lo - self.null), abs(hi - self.null)) for lo, hi in self.gen) or 1.0


class Effect:
    """Base class of a physical effect. Subclass it, set the class attributes and implement ``apply``.

    Class attributes:
        name: registry key (snake_case).
        title: human-readable name.
        stages: the chain stages ``apply`` is called at (subset of ``STAGES``).
        index: "joint" (the column is a joint, joint side) or "motor" (motor i, named after joint i).
        params: the parameters.
        screen: "score" (Lagrange-multiplier test from the Jacobian at the null) or "profile"
            (likelihood profiled over a grid of ``profile_param``: for effects that are not
            differentiable at their null, e.g. saturation limits).
        profile_param: the parameter profiled when ``screen == "profile"``.
        channels: output channels the effect changes ("tau_m", "tau_j", "enc_err").
        description: what physics the effect stands for (one paragraph, with the equation).
        warp: stage -> ``@wp.func`` of the Warp backend, signature
            ``(c: ChainCtx, env: int, leg: int, col: int, slot: int)``: it reads and writes the context's
            arrays for env ``env`` (the thread handles leg ``leg``; ``col`` is the effect's column, ``slot``
            its row in ``c.theta`` and ``c.state``). Empty: the effect cannot be simulated.
        state_floats: floats of per-env state the Warp stages keep between chain steps (may depend on the
            chain step ``dt``: override ``state_size``).
        excitation: what a recording needs to show the effect (the workbench quotes it when two
            explanations fit a log equally).
        current_sensed: for a "motor" stage effect, whether the motor's current carries it (True: a driver
            dead band, a current limit). False for a torque at the shaft that is no current (cogging) or a
            change of the torque per ampere (thermal derating): the chain applies such effects to the torque
            from the current, s (1 - lambda) u, which its stage functions see in place of u (``sig.u``,
            ``c.u``), after the output tau_m (current sensing) is taken; the torque that drives the joints,
            the tendons and the motor's memory includes them.
    """

    name: ClassVar[str] = ""
    title: ClassVar[str] = ""
    stages: ClassVar[tuple[str, ...]] = ()
    index: ClassVar[str] = "joint"
    params: ClassVar[tuple[Param, ...]] = ()
    screen: ClassVar[str] = "score"
    profile_param: ClassVar[str | None] = None
    channels: ClassVar[tuple[str, ...]] = ()
    description: ClassVar[str] = ""
    warp: ClassVar[dict[str, Any]] = {}
    state_floats: ClassVar[int] = 0
    excitation: ClassVar[str] = "motion that exercises the effect's stage over its whole range"
    current_sensed: ClassVar[bool] = True

    # ------------------------------------------------------------------ definition checks
    @classmethod
    def check_definition(cls) -> None:
        """Raise EffectError if the class attributes are inconsistent (called by the registry)."""
        where = f"effect {cls.__name__}"
        if not cls.name or not cls.name.isidentifier():
            raise EffectError(f"{where}: 'name' must be a non-empty identifier, got {cls.name!r}")
        where = f"effect {cls.name!r}"
        if not cls.stages or any(s not in STAGES for s in cls.stages):
            raise EffectError(f"{where}: 'stages' must be a non-empty subset of {STAGES}, got {cls.stages}")
        if cls.index not in INDEX_KINDS:
            raise EffectError(f"{where}: 'index' must be one of {INDEX_KINDS}, got {cls.index!r}")
        if not cls.params or not all(isinstance(p, Param) for p in cls.params):
            raise EffectError(f"{where}: 'params' must be a non-empty tuple of Param")
        names = [p.name for p in cls.params]
        if len(set(names)) != len(names):
            raise EffectError(f"{where}: duplicate parameter names {names}")
        if cls.screen not in SCREENS:
            raise EffectError(f"{where}: 'screen' must be one of {SCREENS}, got {cls.screen!r}")
        if cls.screen == "profile" and cls.profile_param not in names:
            raise EffectError(f"{where}: screen 'profile' needs profile_param among {names}")
        if not cls.channels or any(c not in ("tau_m", "tau_j", "enc_err") for c in cls.channels):
            raise EffectError(f"{where}: 'channels' must name tau_m, tau_j and/or enc_err, got {cls.channels}")
        if not cls.current_sensed and tuple(cls.stages) != ("motor",):
            raise EffectError(f"{where}: current_sensed = False needs stages ('motor',), got {cls.stages}")
        if cls.apply is Effect.apply:
            raise EffectError(f"{where}: must implement apply()")
        if cls.warp and set(cls.warp) != set(cls.stages):
            raise EffectError(f"{where}: 'warp' must give one function for each of its stages {cls.stages}, "
                              f"got {sorted(cls.warp)}")

    @classmethod
    def simulatable(cls) -> bool:
        """Whether the Warp backend can run the effect (it has a Warp function for every stage)."""
        return bool(cls.warp)

    def state_size(self, dt: float) -> int:
        """Floats of per-env state the Warp stages need at chain step ``dt`` (s)."""
        return int(self.state_floats)

    # ------------------------------------------------------------------ parameters
    @classmethod
    def param_names(cls) -> tuple[str, ...]:
        return tuple(p.name for p in cls.params)

    @classmethod
    def null(cls) -> np.ndarray:
        """The null parameter vector (p,)."""
        return np.array([p.null for p in cls.params], dtype=np.float64)

    @classmethod
    def lower(cls) -> np.ndarray:
        return np.array([p.lower for p in cls.params], dtype=np.float64)

    @classmethod
    def upper(cls) -> np.ndarray:
        return np.array([p.upper for p in cls.params], dtype=np.float64)

    @classmethod
    def scales(cls) -> np.ndarray:
        return np.array([p.scale for p in cls.params], dtype=np.float64)

    @classmethod
    def discrete(cls) -> np.ndarray:
        """(p,) bool: the discrete (integer design) parameters, which the fit holds at their value."""
        return np.array([p.discrete for p in cls.params], dtype=bool)

    @classmethod
    def to_vector(cls, values: dict[str, float] | np.ndarray | None) -> np.ndarray:
        """Parameter vector from a name -> value dict (missing names take their null) or an array."""
        if values is None:
            return cls.null()
        if isinstance(values, dict):
            unknown = set(values) - set(cls.param_names())
            if unknown:
                raise EffectError(f"effect {cls.name!r}: unknown parameter(s) {sorted(unknown)} "
                                  f"(parameters: {', '.join(cls.param_names())})")
            vec = cls.null()
            for i, p in enumerate(cls.params):
                if p.name in values:
                    vec[i] = float(values[p.name])
        else:
            vec = np.array(values, dtype=np.float64).reshape(-1)
            if vec.shape != (len(cls.params),):
                raise EffectError(f"effect {cls.name!r}: expected {len(cls.params)} parameters, got {vec.shape[0]}")
        if not np.all(np.isfinite(vec)):
            raise EffectError(f"effect {cls.name!r}: parameters must be finite, got {vec.tolist()}")
        disc = cls.discrete()
        vec[disc] = np.round(vec[disc])  # an integer design parameter: the value the chain uses
        lo, hi = cls.lower(), cls.upper()
        bad = np.flatnonzero((vec < lo) | (vec > hi))
        if bad.size:
            p = cls.params[int(bad[0])]
            unit = "" if p.unit in ("1", "") else f" {p.unit}"
            raise EffectError(f"effect {cls.name!r}: {p.name} = {float(vec[bad[0]])!r}{unit} outside its physical "
                              f"bounds [{float(p.lower)!r}, {float(p.upper)!r}]")
        return vec

    @classmethod
    def to_dict(cls, vec: np.ndarray) -> dict[str, float]:
        return {p.name: float(v) for p, v in zip(cls.params, np.asarray(vec).reshape(-1))}

    def random_params(self, rng: np.random.Generator, inputs: ChainInputs, joint: int) -> np.ndarray:
        """Parameters drawn from each Param's ``gen`` intervals (override for coupled draws)."""
        vec = np.empty(len(self.params))
        for i, p in enumerate(self.params):
            lo, hi = p.gen[int(rng.integers(len(p.gen)))]
            # a discrete parameter: an integer of the interval, each equally likely
            vec[i] = rng.integers(math.ceil(lo), math.floor(hi) + 1) if p.discrete else rng.uniform(lo, hi)
        return vec

    # ------------------------------------------------------------------ physics
    def applicable(self, inputs: ChainInputs, joint: int) -> bool:
        """Whether the effect makes sense on this column (e.g. tendon effects only on tendon joints)."""
        return True

    def apply(self, stage: str, sig: Signals, theta: np.ndarray, joint: int, inputs: ChainInputs) -> None:
        """Modify ``sig`` in place at ``stage`` for column ``joint``.

        Args:
            stage: one of ``self.stages``.
            sig: the chain signals, arrays (C, T, D).
            theta: parameters (C, p), one row per candidate (a row may be broadcast, C = 1).
            joint: column index in [0, D).
            inputs: the chain's inputs and constants (read-only).
        """
        raise NotImplementedError

    def absorb(self, theta: np.ndarray, joint: int, inputs: ChainInputs) -> dict[str, Any] | None:
        """Express the fitted effect as changes of nominal actuator parameters, if it is one.

        Returns a dict of ``ActuatorParams`` field -> new value, or None (the effect is exported into
        the ``[[effects]]`` section instead).
        """
        return None


@dataclass(frozen=True)
class EffectInstance:
    """An effect added to the model on one column, with its current parameter vector."""

    effect: Effect
    joint: int
    theta: np.ndarray

    def __post_init__(self) -> None:
        vec = self.effect.to_vector(self.theta)
        vec.setflags(write=False)
        object.__setattr__(self, "theta", vec)

    @property
    def name(self) -> str:
        return self.effect.name

    def with_theta(self, theta: np.ndarray) -> EffectInstance:
        return EffectInstance(self.effect, self.joint, np.asarray(theta, dtype=np.float64))

    def label(self, joint_names: list[str] | tuple[str, ...]) -> str:
        """e.g. ``coulomb_viscous@left_knee_pitch``."""
        return f"{self.effect.name}@{joint_names[self.joint]}"
