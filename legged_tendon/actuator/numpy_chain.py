"""The NumPy backend of the actuator chain (float64): one chain step for a batch of envs, the
controller's bound of a log, and the workbench's chain over a whole log with effects.

``chain_step`` is the simulator's chain (``warp_chain.WarpChain``, without effects) in NumPy: the
reference the Warp kernel is tested against, built from the same ``ActuatorSpec``. ``controller_bound``
recomputes the clip bound a controller applied from logged states with the same stage functions.

``run_chain`` maps logged inputs to the measured outputs of the actuator domain::

    u = tau_cmd                          commanded motor torque (N*m, motor side)
      -> [command effects]               delay, motor lag ...
      -> clip(u, [lo, hi])               the controller's bound interval [tau_m_bound_lo, tau_m_bound]
                                         (computed from the logged states, or logged)
      -> [motor effects]                 driver dead band, current / torque-speed saturation ...
      -> s (1 - lambda) u                motor torque from the current (s: motor strength): what the
                                         current sensor sees                        -> output "tau_m"
      -> [motor effects, not sensed]     on that torque: cogging, thermal derating (Effect.current_sensed
                                         = False; their stage function sees the torque in place of u)
      -> tau_m                           applied motor torque
      -> tau_j = A tau_m                 torque map A = diag(k) J_m2j
      -> [transmission effects]          coupling error, efficiency, capstan friction
      -> [joint effects]                 joint friction
      -> [sensor effects]                joint-torque sensor             -> output "tau_j"
    enc = c * tau_m[t-1]                 motor-encoder error theta_m - A^T q (rad, motor side):
      -> [encoder effects]               tendon stretch c = 1/(K r_m^2) ("stretch" convention, else 0)
                                                                         -> output "enc_err"

With no effects (or every effect at its null value) the outputs are exactly those of ``chain_step``
for the same command and bound (tested). Every signal has a leading candidate axis C: the chain
evaluates C parameter sets at once.

The stretch uses the previous sample's applied torque, as the simulator's chain does (no algebraic
loop between encoders, bound and torque).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from legged_tendon.actuator.effects.base import STAGES, EffectInstance
from legged_tendon.actuator.modes import ELASTIC_MODES
from legged_tendon.actuator.spec import ActuatorSpec, ChainUse
from legged_tendon.assets.actuator_params import ActuatorParams
from legged_tendon.kernels import error_model_ref as er
from legged_tendon.kernels import torque_bound_ref as tb

OUTPUTS = ("tau_m", "tau_j", "enc_err")
ENCODER_TORQUE = ("previous", "same")
ELASTIC = ELASTIC_MODES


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
        bound: (T, D) the upper end of the controller's motor-torque clip interval, N*m.
        q, qd: (T, D) joint position (rad) and velocity (rad/s) the physics sees.
        w_m: (T, D) motor velocity A^T qd, rad/s.
        strength: (D,) motor strength factor (1 = nominal).
        tau_prev0: (D,) applied motor torque before the first sample (None: the first sample's own).
        spec: the actuator spec the constants come from.
        encoder_torque: which applied torque stretches the tendon in the encoder reading of sample t:
            "previous" (sample t-1: the simulator's order, at its own step) or "same" (sample t: a robot's
            encoders and current sensors sampled together, or a simulator log taken every few physics
            steps, where the previous *physics step* is much closer to sample t than to t-1).
        tau_enc: (T, D) the applied motor torque each encoder reading reflects, when the log has it (a
            simulator log's ``x_tau_m_enc``); it replaces ``encoder_torque``'s choice.
        bound_lo: (T, D) the lower end of the clip interval, N*m (None: -bound, a symmetric bound). Note that
            ``with_signals(bound=...)`` keeps it: give both ends when the bound is not symmetric.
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
    strength: np.ndarray | None = None
    tau_prev0: np.ndarray | None = None
    spec: ActuatorSpec | None = None
    encoder_torque: str = "previous"
    tau_enc: np.ndarray | None = None
    bound_lo: np.ndarray | None = None

    @property
    def clip_lo(self) -> np.ndarray:
        """The lower end of the clip interval, (T, D) N*m (-bound where ``bound_lo`` is None)."""
        return -self.bound if self.bound_lo is None else self.bound_lo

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
    def build(cls, spec: ActuatorSpec | ActuatorParams, *, tau_cmd: np.ndarray, bound: np.ndarray, q: np.ndarray,
              qd: np.ndarray, dt: float, joint_names: Sequence[str] | None = None, elastic: str | None = None,
              strength: np.ndarray | None = None, tau_prev0: np.ndarray | None = None,
              encoder_torque: str = "previous", tau_enc: np.ndarray | None = None,
              bound_lo: np.ndarray | None = None) -> ChainInputs:
        """Inputs from an actuator spec (or a parameter file: the coupled tendon chain) and (T, D) signals.

        ``bound`` is the upper end of the clip interval, ``bound_lo`` its lower end (None: -bound).

        ``elastic`` None = the spec's convention ("none" for a parameter file). ValueError on
        inconsistent shapes."""
        if isinstance(spec, ActuatorParams):
            M = spec.joints_per_leg
            D = np.shape(tau_cmd)[1] if np.ndim(tau_cmd) == 2 else M
            if D % M:
                raise ValueError(f"tau_cmd: expected (T >= 2, L*{M}) samples, got shape {np.shape(tau_cmd)}")
            spec = ActuatorSpec.build(spec, ChainUse(elastic=elastic or "none"), num_legs=D // M,
                                      joint_names=joint_names, effects=())
        elastic = spec.use.elastic if elastic is None else elastic
        if elastic not in ELASTIC:
            raise ValueError(f"elastic: expected one of {ELASTIC}, got {elastic!r}")
        if encoder_torque not in ENCODER_TORQUE:
            raise ValueError(f"encoder_torque: expected one of {ENCODER_TORQUE}, got {encoder_torque!r}")
        M = spec.M
        arrs = {n: np.ascontiguousarray(a, dtype=np.float64) for n, a in
                (("tau_cmd", tau_cmd), ("bound", bound), ("q", q), ("qd", qd))}
        shape = arrs["tau_cmd"].shape
        if len(shape) != 2 or shape[1] != spec.D or shape[0] < 2:
            raise ValueError(f"tau_cmd: expected (T >= 2, {spec.D}) samples, got shape {shape}")
        if tau_enc is not None:
            arrs["tau_enc"] = np.ascontiguousarray(tau_enc, dtype=np.float64)
        if bound_lo is not None:
            arrs["bound_lo"] = np.ascontiguousarray(bound_lo, dtype=np.float64)
        for n, a in arrs.items():
            if a.shape != shape:
                raise ValueError(f"{n}: expected shape {shape} like tau_cmd, got {a.shape}")
        names = tuple(joint_names) if joint_names is not None else spec.joint_names
        if len(names) != shape[1]:
            raise ValueError(f"joint_names: expected {shape[1]} names, got {len(names)}")
        if not dt > 0:
            raise ValueError(f"dt must be > 0 s, got {dt}")
        comp = spec.compliance(spec.K, elastic)
        w_m = spec.leg_apply(spec.A.T, arrs["qd"])
        st = spec.strength if strength is None else np.broadcast_to(np.asarray(strength, dtype=np.float64), (spec.D,))
        prev0 = None if tau_prev0 is None else np.broadcast_to(np.asarray(tau_prev0, dtype=np.float64), (spec.D,))
        lam = np.asarray(spec.lam) if spec.apply_err else np.zeros(spec.D)
        return cls(dt=float(dt), joint_names=names, num_legs=spec.num_legs, M=M, A=np.asarray(spec.A),
                   k=np.asarray(spec.k), lam=lam, peak_m=np.asarray(spec.peak_m),
                   r_m=np.asarray(spec.r_m), tendon=np.asarray(spec.tendon), coupled=spec.coupled, K=spec.K,
                   compliance=comp, elastic=elastic, tau_cmd=arrs["tau_cmd"], bound=arrs["bound"], q=arrs["q"],
                   qd=arrs["qd"], w_m=w_m, strength=np.asarray(st), tau_prev0=prev0, spec=spec,
                   encoder_torque=encoder_torque, tau_enc=arrs.get("tau_enc"), bound_lo=arrs.get("bound_lo"))

    def with_signals(self, **changes: np.ndarray) -> ChainInputs:
        return replace(self, **changes)


@dataclass
class Signals:
    """Chain signals, each (C, T, D) float64 (None until the chain has computed it).

    Attributes:
        u: motor command (command and motor stages), N*m.
        u_cmd: the command kept while the motor effects the current does not carry act on the torque (in u).
        tau_m: applied motor torque, N*m (drives the joints; the tendons' and the next step's memory).
        tau_m_meas: the motor torque the current sensor sees, N*m (output "tau_m"; None: tau_m).
        tau_j: joint torque at the joint, N*m.
        tau_j_meas: joint-torque sensor reading, N*m (output "tau_j").
        enc: motor-encoder error theta_m - A^T q, rad motor side (output "enc_err").
    """

    u: np.ndarray | None = None
    tau_m: np.ndarray | None = None
    tau_j: np.ndarray | None = None
    u_cmd: np.ndarray | None = None
    tau_m_meas: np.ndarray | None = None
    tau_j_meas: np.ndarray | None = None
    enc: np.ndarray | None = None
    prev0: np.ndarray | None = None
    enc_same: bool = False
    enc_meas: np.ndarray | None = None
    _prev: np.ndarray | None = field(default=None, repr=False)

    @property
    def C(self) -> int:
        return int(self.u.shape[0])

    @property
    def tau_m_prev(self) -> np.ndarray:
        """Applied motor torque of the previous sample, (C, T, D); before the first sample ``prev0`` (the
        inputs' ``tau_prev0``), else the first sample repeats."""
        if self._prev is None:
            prev = np.empty_like(self.tau_m)
            prev[:, 1:] = self.tau_m[:, :-1]
            prev[:, 0] = self.tau_m[:, 0] if self.prev0 is None else self.prev0
            self._prev = prev
        return self._prev

    @property
    def tau_enc(self) -> np.ndarray:
        """The applied motor torque that stretches the tendon in each encoder reading, (C, T, D): the same
        sample's or the previous one's (``ChainInputs.encoder_torque``)."""
        if self.enc_meas is not None:
            return np.broadcast_to(self.enc_meas[None], self.tau_m.shape)
        return self.tau_m if self.enc_same else self.tau_m_prev

    def outputs(self) -> dict[str, np.ndarray]:
        tau_m = self.tau_m if self.tau_m_meas is None else self.tau_m_meas
        return {"tau_m": tau_m, "tau_j": self.tau_j_meas, "enc_err": self.enc}

    def copy_broadcast(self, C: int) -> Signals:
        """A copy with every present array repeated to C candidates."""
        rep = lambda a: None if a is None else np.repeat(a, C, axis=0) if a.shape[0] == 1 else a.copy()
        return Signals(rep(self.u), rep(self.tau_m), rep(self.tau_j), rep(self.u_cmd), rep(self.tau_m_meas),
                       rep(self.tau_j_meas), rep(self.enc), self.prev0, self.enc_same, self.enc_meas)


def leg_map(A: np.ndarray, x: np.ndarray, M: int) -> np.ndarray:
    """y[..., leg] = A @ x[..., leg] for x (C, T, L*M)."""
    C, T, D = x.shape
    return np.einsum("ij,ctlj->ctli", A, x.reshape(C, T, D // M, M)).reshape(C, T, D)


# The chain as an ordered list of steps: effect stages and the nominal operations between them. SHAFT: the motor
# effects the current does not carry (Effect.current_sensed = False), on the torque from the current.
SHAFT = "shaft"
_STEPS = ("command", "_clip", "motor", "_gain", SHAFT, "_torque", "transmission", "joint", "_sensor", "sensor",
          "_encoder", "encoder")


def _nominal(step: str, sig: Signals, inp: ChainInputs) -> None:
    if step == "_clip":
        np.clip(sig.u, inp.clip_lo, inp.bound, out=sig.u)
    elif step == "_gain":  # the torque from the current; the shaft effects then act on it in place of u
        gain = 1.0 - inp.lam if inp.strength is None else inp.strength * (1.0 - inp.lam)
        sig.tau_m_meas = sig.u * gain
        sig.u_cmd, sig.u = sig.u, sig.tau_m_meas.copy()
    elif step == "_torque":
        sig.tau_m, sig.u, sig.u_cmd = sig.u, sig.u_cmd, None
        sig.tau_j = leg_map(inp.A, sig.tau_m, inp.M)
        sig._prev = None
        sig.prev0 = inp.tau_prev0
        sig.enc_same = inp.encoder_torque == "same"
        sig.enc_meas = inp.tau_enc
    elif step == "_sensor":
        sig.tau_j_meas = sig.tau_j.copy()
    elif step == "_encoder":
        sig.enc = sig.tau_enc * inp.compliance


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
    by_stage: dict[str, list[tuple[EffectInstance, np.ndarray]]] = {s: [] for s in (*STAGES, SHAFT)}
    for inst, t in zip(instances, th):
        if t.shape[0] not in (1, C):
            raise ValueError(f"thetas for {inst.name}: expected 1 or {C} rows, got {t.shape[0]}")
        for s in inst.effect.stages:
            by_stage[SHAFT if s == "motor" and not inst.effect.current_sensed else s].append((inst, t))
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
            inst.effect.apply("motor" if step == SHAFT else step, sig, t, inst.joint, inp)
    return sig, snapshots


def first_stage(instances: Sequence[EffectInstance]) -> str:
    """The earliest stage any of the instances acts at."""
    return min((s for inst in instances for s in inst.effect.stages), key=STAGES.index)


def workbench_spec(params: ActuatorParams, joint_names: Sequence[str], elastic: str = "none") -> ActuatorSpec:
    """The robot's chain as the workbench replays a log: the coupled tendon chain of the parameter file (no
    effects: the workbench adds its own), encoders under ``elastic``."""
    M = params.joints_per_leg
    if len(joint_names) % M:
        raise ValueError(f"joint_names: {len(joint_names)} joints do not fit {M} joints per leg")
    return ActuatorSpec.build(params, ChainUse(elastic=elastic), len(joint_names) // M, joint_names, effects=())


# ---------------------------------------------------------------------------------------- one chain step
def _per_env(x: np.ndarray | float | None, default: np.ndarray | float, shape: tuple[int, ...]) -> np.ndarray:
    v = default if x is None else x
    return np.broadcast_to(np.asarray(v, dtype=np.float64), shape)


def chain_step(spec: ActuatorSpec, q: np.ndarray, qd: np.ndarray, actions: np.ndarray, tau_prev: np.ndarray, *,
               K: np.ndarray | float | None = None, lam: np.ndarray | None = None, eps: np.ndarray | float | None = None,
               strength: np.ndarray | None = None, m_meas: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """One step of the simulator's chain for N envs, without effects (the Warp kernel's reference).

    Args:
        spec: the actuator spec.
        q, qd: (N, D) joint position (rad) and velocity (rad/s).
        actions: (N, D) policy actions (P: target offsets / action_scale; T: torques / action_scale); a
            non-finite entry counts as 0 (as in the Warp kernel).
        tau_prev: (N, D) applied motor torque of the previous step, N*m.
        K: tendon stiffness per env (N,) or scalar, N/m (default: the file's); lam: (N, D) attenuation (the
            direct model has no error model: ignored there, as the Warp chain does);
            eps: (N,) or scalar bound regulariser, rad/s; strength: (N, D) motor strength.
        m_meas: (N, D) measured motor positions (rad) instead of the simulated encoders.

    Returns:
        The chain's per-sample buffers (``warp_chain.BUFFERS``) and ``penalty`` (N, L), N*m.
    """
    n, D, L, M = q.shape[0], spec.D, spec.num_legs, spec.M
    A = spec.A
    Kv = _per_env(K, spec.K, (n,))
    lamv = _per_env(lam, spec.lam, (n, D)) if spec.coupled_model else np.zeros((n, D))  # direct: no error model
    epsv = _per_env(eps, spec.eps, (n,))
    sv = _per_env(strength, spec.strength, (n, D))
    m_vel = spec.leg_apply(A.T, qd)
    rigid = spec.leg_apply(A.T, q)
    m_pos = m_meas if m_meas is not None else rigid + spec.compliance(Kv) * tau_prev
    actions = np.where(np.isfinite(actions), actions, 0.0)  # as the Warp kernel: a non-finite action counts as 0
    q_target = spec.q_default + actions * spec.action_scale
    A_invT = spec.A_inv.T
    if spec.use.control_type == "P":
        m_target = spec.leg_apply(A.T, q_target)
        tau_pd = spec.kp * (q_target - spec.leg_apply(A_invT, m_pos)) - spec.kd * spec.leg_apply(A_invT, m_vel)
        tau_cmd = spec.leg_apply(spec.A_inv, tau_pd)
    else:
        m_target = m_pos.copy()
        tau_pd = np.zeros_like(q)
        tau_cmd = actions * spec.action_scale
    err = er.error_terms(m_pos, m_target, q, tau_prev, lamv, Kv, spec.r_m[:M], spec.stage, spec.upstream, A, L)
    sign = "signed" if spec.signed_delta else "abs"
    args = (spec.k, spec.p_limit, spec.peak, spec.w_max, epsv)
    safe_lo, safe = tb.joint_torque_bound(qd, err["dtau"], *args, spec.safe_mode, sign)
    clip_lo, clip = tb.joint_torque_bound(qd, err["dtau"], *args, spec.clip_mode, sign)
    m_lo, m_hi = tb.motor_torque_bound(clip, A, spec.peak_m[:M], spec.mapping, L, b_j_lo=clip_lo)
    pen = tb.soft_limit_excess(tau_cmd, m_hi, spec.soft, m_lo).reshape(n, L, M).sum(-1)
    att = 1.0 - lamv if spec.apply_err else 1.0
    u = tb.clip_torque(tau_cmd, m_hi, m_lo)
    tau_m = u * sv * att
    tau_j = spec.leg_apply(A, tau_m)
    return {"q_meas": np.array(q, dtype=np.float64), "qd_meas": np.array(qd, dtype=np.float64), "q_target": q_target,
            "tau_pd": tau_pd, "m_pos": m_pos, "m_vel": m_vel, "m_target": m_target,
            "enc": m_pos - rigid, "e1": err["e1"], "e2": err["e2"], "dtau_e": err["dtau_e"], "dtau": err["dtau"],
            "tau_cmd": tau_cmd, "u": u, "tau_j_safe": safe, "tau_j_safe_lo": safe_lo, "b_j_clip": clip,
            "b_j_clip_lo": clip_lo, "tau_m_bound": m_hi, "tau_m_bound_lo": m_lo,
            "tau_m": tau_m, "tau_m_meas": tau_m, "tau_j": tau_j, "tau_j_meas": tau_j, "tau_m_enc": np.array(tau_prev, dtype=np.float64),
            "penalty": pen}


def controller_bound(spec: ActuatorSpec, q: np.ndarray, qd: np.ndarray, m_pos: np.ndarray, tau_prev: np.ndarray,
                     clip_mode: str | None = None) -> dict[str, np.ndarray]:
    """The controller's bound recomputed from logged states, (T, D) each.

    The robot's controller clips the commanded motor torque into ``tau_m_bound`` computed from what it
    measured at that tick: joint velocity, motor and joint encoders (the tendon error), the last applied
    motor torque (the motor-error term). Same stage functions as ``chain_step``.

    Returns ``{"tau_j_safe", "tau_j_safe_lo", "b_j_clip", "b_j_clip_lo", "tau_m_bound", "tau_m_bound_lo", "dtau"}``
    (bound intervals: upper ends and signed lower ends, N*m).
    """
    L, M = spec.num_legs, spec.M
    n = q.shape[0]
    lam = np.broadcast_to(spec.lam, (n, spec.D))
    err = er.error_terms(m_pos, m_pos, q, tau_prev, lam, spec.K, spec.r_m[:M], spec.stage, spec.upstream, spec.A, L)
    sign = "signed" if spec.signed_delta else "abs"
    args = (spec.k, spec.p_limit, spec.peak, spec.w_max, spec.eps)
    safe_lo, safe = tb.joint_torque_bound(qd, err["dtau"], *args, spec.safe_mode, sign)
    mode = clip_mode or spec.clip_mode
    b_lo, b_j = (safe_lo, safe) if mode == spec.safe_mode else tb.joint_torque_bound(qd, err["dtau"], *args, mode, sign)
    m_lo, b_m = tb.motor_torque_bound(b_j, spec.A, spec.peak_m[:M], spec.mapping, L, b_j_lo=b_lo)
    return {"tau_j_safe": safe, "tau_j_safe_lo": safe_lo, "b_j_clip": b_j, "b_j_clip_lo": b_lo, "tau_m_bound": b_m,
            "tau_m_bound_lo": m_lo, "dtau": err["dtau"]}
