"""The actuator chain of the workbench: the kernels' NumPy references plus effects, in float64.

The chain maps logged inputs to the measured outputs of the actuator domain::

    u = tau_cmd                          commanded motor torque (N*m, motor side)
      -> [command effects]               delay, motor lag ...
      -> clip(u, +-tau_m_bound)          the controller's bound (computed from the logged states)
      -> [motor effects]                 driver dead band, current / torque-speed saturation ...
      -> tau_m = (1 - lambda) u          applied motor torque            -> output "tau_m"
      -> tau_j = A tau_m                 torque map A = diag(k) J_m2j
      -> [transmission effects]          coupling error, efficiency, capstan friction
      -> [joint effects]                 joint friction
      -> [sensor effects]                joint-torque sensor             -> output "tau_j"
    enc = c * tau_m[t-1]                 motor-encoder error theta_m - A^T q (rad, motor side):
      -> [encoder effects]               tendon stretch c = 1/(K r_m^2) ("stretch" convention, else 0)
                                                                         -> output "enc_err"

With no effects (or every effect at its null value) the outputs are exactly those of
``kernels.chain_ref.actuator_chain_ref`` for the same command and bound (tested). Every signal has a
leading candidate axis C: the chain evaluates C parameter sets at once.

The stretch uses the previous sample's applied torque, as the simulator's chain does (no algebraic
loop between encoders, bound and torque).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from legged_tendon.assets.actuator_params import ActuatorParams
from legged_tendon.sysid.effects.base import STAGES, EffectInstance

OUTPUTS = ("tau_m", "tau_j", "enc_err")
ELASTIC = ("none", "stretch", "residual")


@dataclass(frozen=True)
class ChainInputs:
    """Everything the chain reads: constants of the robot and the input signals of one log.

    Attributes:
        dt: sample period, s.
        joint_names: D names, left leg then right.
        num_legs, M: legs and joints per leg (D = num_legs * M).
        A: torque map of one leg (M, M): tau_j = A tau_m.
        k, lam, peak_m, r_m: per column (D,): ratio, attenuation lambda, motor peak torque (N*m),
            motor pulley radius (m).
        tendon: (D,) bool, joints driven through a tendon stage.
        coupled: per-leg indices of the coupled joints (rows/columns of the coupling block).
        K: nominal tendon stiffness, N/m.
        compliance: (D,) nominal motor-side compliance, rad/(N*m) (1/(K r_m^2) for tendon motors under
            the "stretch" convention, else 0).
        elastic: encoder convention: "none" / "residual" (encoders see no nominal stretch) or "stretch".
        tau_cmd: (T, D) commanded motor torque, N*m.
        bound: (T, D) the controller's motor-torque clip bound, N*m.
        q, qd: (T, D) joint position (rad) and velocity (rad/s) the physics sees.
        w_m: (T, D) motor velocity A^T qd, rad/s.
    """

    dt: float
    joint_names: tuple[str, ...]
    num_legs: int
    M: int
    A: np.ndarray
    k: np.ndarray
    lam: np.ndarray
    peak_m: np.ndarray
    r_m: np.ndarray
    tendon: np.ndarray
    coupled: tuple[int, ...]
    K: float
    compliance: np.ndarray
    elastic: str
    tau_cmd: np.ndarray
    bound: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    w_m: np.ndarray

    @property
    def T(self) -> int:
        return int(self.tau_cmd.shape[0])

    @property
    def D(self) -> int:
        return int(self.tau_cmd.shape[1])

    def leg_of(self, col: int) -> tuple[int, int]:
        """(leg, index within the leg) of a column."""
        return divmod(int(col), self.M)

    @classmethod
    def build(cls, params: ActuatorParams, *, tau_cmd: np.ndarray, bound: np.ndarray, q: np.ndarray,
              qd: np.ndarray, dt: float, joint_names: Sequence[str], elastic: str = "none") -> ChainInputs:
        """Inputs from actuator parameters and (T, D) signals; ValueError on inconsistent shapes."""
        if elastic not in ELASTIC:
            raise ValueError(f"elastic: expected one of {ELASTIC}, got {elastic!r}")
        M = params.joints_per_leg
        arrs = {n: np.ascontiguousarray(a, dtype=np.float64) for n, a in
                (("tau_cmd", tau_cmd), ("bound", bound), ("q", q), ("qd", qd))}
        shape = arrs["tau_cmd"].shape
        if len(shape) != 2 or shape[1] % M or shape[0] < 2:
            raise ValueError(f"tau_cmd: expected (T >= 2, L*{M}) samples, got shape {shape}")
        for n, a in arrs.items():
            if a.shape != shape:
                raise ValueError(f"{n}: expected shape {shape} like tau_cmd, got {a.shape}")
        if len(joint_names) != shape[1]:
            raise ValueError(f"joint_names: expected {shape[1]} names, got {len(joint_names)}")
        if not dt > 0:
            raise ValueError(f"dt must be > 0 s, got {dt}")
        L = shape[1] // M
        A = params.torque_map()
        tile = lambda x: np.tile(np.asarray(x, dtype=np.float64), L)
        tendon = tile(params.tendon_stage > 0) > 0
        r_m = tile(params.r_m)
        comp = np.zeros(shape[1])
        if elastic == "stretch":
            comp[tendon] = 1.0 / (params.K * r_m[tendon] ** 2)
        w_m = np.einsum("ji,tlj->tli", A, arrs["qd"].reshape(-1, L, M)).reshape(shape)
        return cls(dt=float(dt), joint_names=tuple(joint_names), num_legs=L, M=M, A=A, k=tile(params.k),
                   lam=tile(params.lam), peak_m=tile(params.peak_torque), r_m=r_m, tendon=tendon,
                   coupled=tuple(params.coupled_joints), K=float(params.K), compliance=comp, elastic=elastic,
                   tau_cmd=arrs["tau_cmd"], bound=arrs["bound"], q=arrs["q"], qd=arrs["qd"], w_m=w_m)

    def with_signals(self, **changes: np.ndarray) -> ChainInputs:
        return replace(self, **changes)


@dataclass
class Signals:
    """Chain signals, each (C, T, D) float64 (None until the chain has computed it).

    Attributes:
        u: motor command (command and motor stages), N*m.
        tau_m: applied motor torque, N*m (output "tau_m").
        tau_j: joint torque at the joint, N*m.
        tau_j_meas: joint-torque sensor reading, N*m (output "tau_j").
        enc: motor-encoder error theta_m - A^T q, rad motor side (output "enc_err").
    """

    u: np.ndarray | None = None
    tau_m: np.ndarray | None = None
    tau_j: np.ndarray | None = None
    tau_j_meas: np.ndarray | None = None
    enc: np.ndarray | None = None
    _prev: np.ndarray | None = field(default=None, repr=False)

    @property
    def C(self) -> int:
        return int(self.u.shape[0])

    @property
    def tau_m_prev(self) -> np.ndarray:
        """Applied motor torque of the previous sample (the first sample repeats), (C, T, D)."""
        if self._prev is None:
            prev = np.empty_like(self.tau_m)
            prev[:, 1:] = self.tau_m[:, :-1]
            prev[:, 0] = self.tau_m[:, 0]
            self._prev = prev
        return self._prev

    def outputs(self) -> dict[str, np.ndarray]:
        return {"tau_m": self.tau_m, "tau_j": self.tau_j_meas, "enc_err": self.enc}

    def copy_broadcast(self, C: int) -> Signals:
        """A copy with every present array repeated to C candidates."""
        rep = lambda a: None if a is None else np.repeat(a, C, axis=0) if a.shape[0] == 1 else a.copy()
        return Signals(rep(self.u), rep(self.tau_m), rep(self.tau_j), rep(self.tau_j_meas), rep(self.enc))


def leg_map(A: np.ndarray, x: np.ndarray, M: int) -> np.ndarray:
    """y[..., leg] = A @ x[..., leg] for x (C, T, L*M)."""
    C, T, D = x.shape
    return np.einsum("ij,ctlj->ctli", A, x.reshape(C, T, D // M, M)).reshape(C, T, D)


# The chain as an ordered list of steps: effect stages and the nominal operations between them.
_STEPS = ("command", "_clip", "motor", "_torque", "transmission", "joint", "_sensor", "sensor", "_encoder",
          "encoder")


def _nominal(step: str, sig: Signals, inp: ChainInputs) -> None:
    if step == "_clip":
        np.clip(sig.u, -inp.bound, inp.bound, out=sig.u)
    elif step == "_torque":
        sig.tau_m = sig.u * (1.0 - inp.lam)
        sig.tau_j = leg_map(inp.A, sig.tau_m, inp.M)
        sig._prev = None
    elif step == "_sensor":
        sig.tau_j_meas = sig.tau_j.copy()
    elif step == "_encoder":
        sig.enc = sig.tau_m_prev * inp.compliance


def run_chain(inp: ChainInputs, instances: Sequence[EffectInstance], thetas: Sequence[np.ndarray] | None = None,
              *, C: int | None = None, resume: tuple[str, dict[str, Signals]] | None = None,
              record: bool = False) -> tuple[Signals, dict[str, Signals]]:
    """Evaluate the chain with effect instances for C candidate parameter sets.

    Args:
        inp: the chain inputs.
        instances: added effects, applied at their stages in list order.
        thetas: per instance a (C_i, p_i) parameter array (C_i = 1 or C); None = each instance's own
            ``theta``.
        C: number of candidates (default: the largest C_i, or 1).
        resume: (stage, snapshots) to start at an effect stage from the signals recorded at its entry
            by an earlier ``record=True`` call with C = 1 (the instances before that stage must be the
            same as then).
        record: also return the signals at the entry of every effect stage (copies).

    Returns:
        (signals, snapshots); snapshots is empty unless ``record``.
    """
    if thetas is None:
        thetas = [inst.theta[None, :] for inst in instances]
    if len(thetas) != len(instances):
        raise ValueError(f"thetas: expected {len(instances)} arrays (one per instance), got {len(thetas)}")
    th = [np.asarray(t, dtype=np.float64).reshape(-1, len(inst.effect.params)) for t, inst in zip(thetas, instances)]
    if C is None:
        C = max([t.shape[0] for t in th] + [1])
    by_stage: dict[str, list[tuple[EffectInstance, np.ndarray]]] = {s: [] for s in STAGES}
    for inst, t in zip(instances, th):
        if t.shape[0] not in (1, C):
            raise ValueError(f"thetas for {inst.name}: expected 1 or {C} rows, got {t.shape[0]}")
        for s in inst.effect.stages:
            by_stage[s].append((inst, t))
    if resume is None:
        start = 0
        sig = Signals(u=np.repeat(inp.tau_cmd[None], C, axis=0))
    else:
        stage, snaps = resume
        start = _STEPS.index(stage)
        sig = snaps[stage].copy_broadcast(C)
    snapshots: dict[str, Signals] = {}
    for step in _STEPS[start:]:
        if step.startswith("_"):
            _nominal(step, sig, inp)
            continue
        if record:
            snapshots[step] = sig.copy_broadcast(sig.C)
        for inst, t in by_stage[step]:
            inst.effect.apply(step, sig, t, inst.joint, inp)
    return sig, snapshots


def first_stage(instances: Sequence[EffectInstance]) -> str:
    """The earliest stage any of the instances acts at."""
    return min((s for inst in instances for s in inst.effect.stages), key=STAGES.index)
