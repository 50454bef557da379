"""The actuator model as one specification that both backends are built from.

``ActuatorSpec.build(params, use, ...)`` takes the robot's parameter file (``ActuatorParams``, with its
``[[effects]]``) and how the chain is used (``ChainUse``: coupled or direct model, P or T control,
clip mode, encoder convention, gains) and derives every per-column array once, in float64:

    A          torque map of one leg: tau_j = A tau_m (coupled: diag(k) J_m2j; direct: I)
    k, peak, p_limit, w_max, peak_m, r_m, tendon        per column (D = L * M, leg-major)
    lam, K, eps, strength                               nominal per-column / scalar parameters
    action_scale, q_default, kp, kd                     per column
    effects                                             effect instances placed on columns

The NumPy backend (``actuator.numpy_chain``) and the Warp backend (``actuator.warp_chain``) read only
this object; neither reads the other's state. The tendon compliance of the simulated encoders is the
one formula both use (``compliance``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from legged_tendon.actuator.effects import EffectError, EffectInstance, get_effect, load_effect_modules
from legged_tendon.actuator.modes import (
    ACTUATOR_MODELS,
    BOUND_MODES,
    CONTROL_TYPES,
    ELASTIC_MODES,
    check_choice,
)
from legged_tendon.assets.actuator_params import ActuatorParams
from legged_tendon.assets.robot_params import JOINT_NAMES, LEG_NAMES


@dataclass(frozen=True)
class ChainUse:
    """How a simulator or a replay uses the chain (the robot's numbers come from the parameter file).

    Attributes:
        model: "coupled" (A = diag(k) J_m2j, error model on) or "direct" (joint torques, A = I, no
            error model; the paper's baseline).
        control_type: "P" (actions are joint-space targets realised by motor-space PD) or "T" (actions
            are motor torques / action_scale).
        clip_mode: bound mode used to clip the command; None = the robot's bound mode; "static" = peak
            torque only (the paper's static baseline).
        elastic: simulated tendon stretch in the encoders: "none" (rigid), "stretch" (theta_m = A^T q +
            tau / (K r^2)), "residual" (only the stretch the nominal stiffness does not predict).
        apply_motor_error: apply the lambda attenuation to the torque the simulator receives.
        action_scale: per joint of one leg (rad for P, N*m for T).
        kp, kd: joint-space impedance per joint of one leg (N*m/rad, N*m*s/rad), realised through A^-1.
        default_q: joint positions the P targets are offsets from, rad: one leg's (M) or all joints' (D).
    """

    model: str = "coupled"
    control_type: str = "P"
    clip_mode: str | None = None
    elastic: str = "residual"
    apply_motor_error: bool = True
    action_scale: tuple[float, ...] = (0.5,) * 5
    kp: tuple[float, ...] = (150.0,) * 5
    kd: tuple[float, ...] = (4.0,) * 5
    default_q: tuple[float, ...] = (0.0,) * 5

    def __post_init__(self) -> None:
        check_choice("actuator.model", self.model, ACTUATOR_MODELS)
        check_choice("control.control_type", self.control_type, CONTROL_TYPES)
        if self.clip_mode is not None:
            check_choice("actuator.clip_mode", self.clip_mode, BOUND_MODES)
        check_choice("actuator.elastic", self.elastic, ELASTIC_MODES)


def _ro(a: Any, dtype: Any = np.float64) -> np.ndarray:
    arr = np.array(a, dtype=dtype)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class ActuatorSpec:
    """Everything the chain computes with, derived once from the parameter file and its use.

    Build with :meth:`build`. Arrays are read-only float64 (int for ``stage``/``upstream``, bool for
    ``tendon``); per-column arrays have D = num_legs * M entries, leg-major (left leg first).
    """

    params: ActuatorParams
    use: ChainUse
    num_legs: int
    joint_names: tuple[str, ...]
    effects: tuple[EffectInstance, ...]
    M: int = field(init=False)
    D: int = field(init=False)
    coupled_model: bool = field(init=False)
    A: np.ndarray = field(init=False)
    A_inv: np.ndarray = field(init=False)
    k: np.ndarray = field(init=False)
    peak: np.ndarray = field(init=False)
    p_limit: np.ndarray = field(init=False)
    w_max: np.ndarray = field(init=False)
    peak_m: np.ndarray = field(init=False)
    r_m: np.ndarray = field(init=False)
    tendon: np.ndarray = field(init=False)
    stage: np.ndarray = field(init=False)
    upstream: np.ndarray = field(init=False)
    coupled: tuple[int, ...] = field(init=False)
    lam: np.ndarray = field(init=False)
    K: float = field(init=False)
    eps: float = field(init=False)
    strength: np.ndarray = field(init=False)
    action_scale: np.ndarray = field(init=False)
    q_default: np.ndarray = field(init=False)
    kp: np.ndarray = field(init=False)
    kd: np.ndarray = field(init=False)
    safe_mode: str = field(init=False)
    clip_mode: str = field(init=False)
    signed_delta: bool = field(init=False)
    mapping: str = field(init=False)
    soft: float = field(init=False)
    apply_err: bool = field(init=False)

    def __post_init__(self) -> None:
        p, u, L = self.params, self.use, int(self.num_legs)
        M = p.joints_per_leg
        if L < 1:
            raise ValueError(f"num_legs: expected >= 1, got {L}")
        if len(u.default_q) not in (M, L * M):
            raise ValueError(f"default_q: expected {M} (one leg) or {L * M} (all joints) entries, got {len(u.default_q)}")
        for name in ("action_scale", "kp", "kd"):
            if len(getattr(u, name)) != M:
                raise ValueError(f"{name}: expected {M} entries (joints per leg), got {len(getattr(u, name))}")
        if len(self.joint_names) != L * M:
            raise ValueError(f"joint_names: expected {L * M} names, got {len(self.joint_names)}")
        coupled = u.model == "coupled"
        tile = lambda x: np.tile(np.asarray(x, dtype=np.float64), L)
        A = p.torque_map() if coupled else np.eye(M)
        setv = lambda name, v: object.__setattr__(self, name, v)
        setv("M", M)
        setv("D", L * M)
        setv("coupled_model", coupled)
        setv("A", _ro(A))
        setv("A_inv", _ro(np.linalg.inv(A)))
        setv("k", _ro(tile(p.k)))
        setv("peak", _ro(tile(p.peak_torque)))
        setv("p_limit", _ro(tile(p.power_limit)))
        setv("w_max", _ro(tile(p.max_speed)))
        setv("peak_m", _ro(tile(p.peak_torque if coupled else p.k * p.peak_torque)))
        setv("r_m", _ro(tile(p.r_m)))
        setv("tendon", _ro(tile(p.tendon_stage > 0) > 0 if coupled else np.zeros(L * M, dtype=bool), bool))
        setv("stage", _ro(p.tendon_stage if coupled else np.zeros(M), np.int64))
        setv("upstream", _ro(p.upstream if coupled else -np.ones(M), np.int64))
        setv("coupled", tuple(int(i) for i in p.coupled_joints) if coupled else ())
        setv("lam", _ro(tile(p.lam) if coupled else np.zeros(L * M)))
        setv("K", float(p.K))
        setv("eps", float(p.epsilon))
        setv("strength", _ro(np.ones(L * M)))
        setv("action_scale", _ro(tile(u.action_scale)))
        setv("q_default", _ro(tile(u.default_q) if len(u.default_q) == M else np.asarray(u.default_q, dtype=np.float64)))
        setv("kp", _ro(tile(u.kp)))
        setv("kd", _ro(tile(u.kd)))
        setv("safe_mode", p.bound_mode)
        setv("clip_mode", u.clip_mode or p.bound_mode)
        setv("signed_delta", p.delta_sign == "signed")
        setv("mapping", p.box_mapping)
        setv("soft", float(p.soft_factor))
        setv("apply_err", bool(u.apply_motor_error and coupled))
        for inst in self.effects:
            if not 0 <= inst.joint < L * M:
                raise EffectError(f"effect {inst.name!r}: column {inst.joint} outside [0, {L * M})")
            if not inst.effect.applicable(self, inst.joint):
                raise EffectError(f"effect {inst.name!r} does not apply to {self.joint_names[inst.joint]} "
                                  f"({'a ' + u.model + ' model' if not coupled else 'not a tendon/coupled joint'})")

    # ------------------------------------------------------------------ construction
    @classmethod
    def build(cls, params: ActuatorParams, use: ChainUse = ChainUse(), num_legs: int = 2,
              joint_names: Sequence[str] | None = None,
              effects: Sequence[EffectInstance] | None = None) -> ActuatorSpec:
        """The spec of ``params`` used as ``use``; ``effects`` None = the file's ``[[effects]]``.

        Raises ValueError / EffectError with a one-line reason (unknown effect or joint, bad parameter,
        an effect that does not apply to its joint)."""
        M = params.joints_per_leg
        names = tuple(joint_names) if joint_names is not None else default_joint_names(num_legs, M)
        if effects is not None:
            return cls(params, use, int(num_legs), names, tuple(effects))
        probe = cls(params, use, int(num_legs), names, ())
        return cls(params, use, int(num_legs), names, tuple(effects_from_params(params, names, probe)))

    def with_effects(self, effects: Sequence[EffectInstance]) -> ActuatorSpec:
        """The same spec with another effect list."""
        return ActuatorSpec(self.params, self.use, self.num_legs, self.joint_names, tuple(effects))

    # ------------------------------------------------------------------ helpers shared by both backends
    def leg_of(self, col: int) -> tuple[int, int]:
        """(leg, index within the leg) of a column."""
        return divmod(int(col), self.M)

    def compliance(self, K: np.ndarray | float, elastic: str | None = None) -> np.ndarray:
        """Motor-side tendon compliance of the simulated encoders, rad/(N*m), shape (..., D), for tendon
        stiffness K (N/m; scalar or per env): 1/(K r^2) ("stretch"), 1/(K r^2) - 1/(K0 r^2) ("residual",
        K0 the file's), 0 ("none", direct model, joints without a tendon). The Warp backend evaluates the
        same expression in its kernel (``chain_kernel.compliance_wp``)."""
        elastic = self.use.elastic if elastic is None else check_choice("elastic", elastic, ELASTIC_MODES)
        Kn = np.asarray(K, dtype=np.float64)[..., None]
        r2 = np.where(self.tendon, self.r_m**2, 1.0)
        if elastic == "none" or not self.coupled_model:
            return np.zeros(Kn.shape[:-1] + (self.D,))
        c = 1.0 / (Kn * r2)
        if elastic == "residual":
            c = c - 1.0 / (self.K * r2)
        return np.where(self.tendon, c, 0.0)

    def leg_apply(self, mat: np.ndarray, x: np.ndarray) -> np.ndarray:
        """y[..., leg] = mat @ x[..., leg] for x (..., D)."""
        sh = x.shape
        xl = np.asarray(x, dtype=np.float64).reshape(sh[:-1] + (self.num_legs, self.M))
        return np.einsum("ij,...lj->...li", mat, xl).reshape(sh)


def default_joint_names(num_legs: int, M: int) -> tuple[str, ...]:
    """Column names when none are given: the biped's joint names for 2 legs of 5, else ``leg<l>_j<i>``."""
    if num_legs == 2 and M == 5:
        return tuple(f"{s}_{j}" for s in LEG_NAMES for j in JOINT_NAMES)
    return tuple(f"leg{leg}_j{i}" for leg in range(num_legs) for i in range(M))


def effects_from_params(params: ActuatorParams, joint_names: Sequence[str],
                        spec: ActuatorSpec | None = None) -> list[EffectInstance]:
    """The ``[[effects]]`` of a parameter file as effect instances on columns.

    ``joint = "*"`` places the effect on every column it applies to (``spec`` decides which; without a
    spec, every column). Raises EffectError naming the file, the effect and the problem (unknown effect
    or joint, bad parameter)."""
    out = []
    names = list(joint_names)
    where = f"{params.path}: " if params.path else ""
    if params.effect_modules:
        load_effect_modules(params.effect_modules, where=str(params.path or "actuator file"))
    for e in params.effects:
        try:
            eff = get_effect(e["name"])
            if e["joint"] == "*":
                theta = eff.to_vector(e["params"])
                cols = [c for c in range(len(names)) if spec is None or eff.applicable(spec, c)]
                if not cols:
                    raise EffectError(f"effect {e['name']!r} with joint '*' applies to no joint")
                out.extend(EffectInstance(eff, c, theta) for c in cols)
                continue
            if e["joint"] not in names:
                raise EffectError(f"effect {e['name']!r} names unknown joint {e['joint']!r} (joints: {', '.join(names)})")
            out.append(EffectInstance(eff, names.index(e["joint"]), eff.to_vector(e["params"])))
        except EffectError as exc:
            raise EffectError(f"{where}{exc}") from None
    return out
