"""The fused actuator chain: one Warp launch per physics substep, one thread per (env, leg).

    actions -> motor command (T: motor torques; P: motor-space PD towards theta_t = A^T q_t with the
               motor stiffness matrix A^-1 diag(kp) A^-T, i.e. tau_m = A^-1 [kp (q_t - q_hat) - kd qd_hat]
               with q_hat = A^-T theta_m read from the motor encoders)
            -> error model (e1, e2, dtau from the motor encoders and the previous applied torque)
            -> dynamic joint bound tau_j,safe (metrics) and clip bound (task's mode)
            -> motor-space bound -> clip + soft-limit penalty (on the unclipped command)
            -> applied motor torque (strength, 1 - lambda attenuation) -> tau_j = A tau_m -> joint_f

Simulated motor encoders: theta_m = A^T q + c * tau_prev (c: tendon compliance per env and joint,
rad/(N*m); 0 = rigid). Replaying logs: pass measured motor positions (``m_meas``) instead.
The reference is ``chain_ref.actuator_chain_ref``; the stage functions are shared with the
single-stage kernels in ``transmission``, ``error_model`` and ``torque_bound``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import warp as wp

from legged_tendon.assets.actuator_params import ActuatorParams
from legged_tendon.kernels._arrays import as_warp
from legged_tendon.kernels.error_model import error_stage
from legged_tendon.kernels.funcs import joint_bound, leg_row, motor_bound
from legged_tendon.kernels.torque_bound_ref import BOUND_MODE_IDS, MAPPING_IDS
from legged_tendon.kernels.transmission import Transmission

CONTROL_TYPES = {"T": 0, "P": 1}
ACTUATOR_MODELS = ("coupled", "direct")
ELASTIC_MODES = ("none", "stretch", "residual")

# per-sample buffers (N, D) the chain fills; names are the log channels' stems
BUFFERS = ("q_target", "tau_pd", "m_pos", "m_vel", "m_target", "e1", "e2", "dtau_e", "dtau", "tau_cmd",
           "tau_j_safe", "b_j_clip", "tau_m_bound", "tau_m", "tau_j")


@wp.kernel
def actuator_chain_kernel(
    q: wp.array2d(dtype=float), qd: wp.array2d(dtype=float), actions: wp.array2d(dtype=float),
    m_meas: wp.array2d(dtype=float), use_meas: int,
    a: wp.array3d(dtype=float), a_inv: wp.array3d(dtype=float), a_T: wp.array3d(dtype=float),
    a_invT: wp.array3d(dtype=float),
    abs_a_inv: wp.array3d(dtype=float), row_abs_sum: wp.array2d(dtype=float),
    control_type: int, action_scale: wp.array(dtype=float), q_default: wp.array(dtype=float),
    kp: wp.array(dtype=float), kd: wp.array(dtype=float),
    K: wp.array(dtype=float), lam: wp.array2d(dtype=float), r_m: wp.array(dtype=float),
    stage: wp.array(dtype=int), upstream: wp.array(dtype=int), compliance: wp.array2d(dtype=float),
    k: wp.array(dtype=float), p_limit: wp.array(dtype=float), peak: wp.array(dtype=float),
    w_max: wp.array(dtype=float), eps: wp.array(dtype=float), safe_mode: int, clip_mode: int,
    signed_delta: int, mapping: int, peak_m: wp.array(dtype=float), soft: float,
    strength: wp.array2d(dtype=float), apply_err: int, M: int,
    tau_prev: wp.array2d(dtype=float),
    q_target: wp.array2d(dtype=float), tau_pd: wp.array2d(dtype=float), m_pos: wp.array2d(dtype=float), m_vel: wp.array2d(dtype=float),
    m_target: wp.array2d(dtype=float), e1: wp.array2d(dtype=float), e2: wp.array2d(dtype=float),
    dtau_e: wp.array2d(dtype=float), dtau: wp.array2d(dtype=float), tau_cmd: wp.array2d(dtype=float),
    tau_j_safe: wp.array2d(dtype=float), b_j_clip: wp.array2d(dtype=float),
    tau_m_bound: wp.array2d(dtype=float), tau_m: wp.array2d(dtype=float), tau_j: wp.array2d(dtype=float),
    joint_f: wp.array2d(dtype=float), penalty: wp.array2d(dtype=float),
):
    env, leg = wp.tid()
    base = leg * M
    # 1. encoders and targets
    for i in range(M):
        c = base + i
        m_vel[env, c] = leg_row(a_T, leg, i, qd, env, M)
        if use_meas != 0:
            m_pos[env, c] = m_meas[env, c]
        else:
            m_pos[env, c] = leg_row(a_T, leg, i, q, env, M) + compliance[env, c] * tau_prev[env, c]
        q_target[env, c] = q_default[c] + actions[env, c] * action_scale[c]
    # 2. motor command
    for i in range(M):
        c = base + i
        if control_type == 1:
            m_target[env, c] = leg_row(a_T, leg, i, q_target, env, M)
            q_hat = leg_row(a_invT, leg, i, m_pos, env, M)
            qd_hat = leg_row(a_invT, leg, i, m_vel, env, M)
            tau_pd[env, c] = kp[c] * (q_target[env, c] - q_hat) - kd[c] * qd_hat
        else:
            m_target[env, c] = m_pos[env, c]
            tau_pd[env, c] = 0.0
    for j in range(M):
        c = base + j
        if control_type == 1:
            tau_cmd[env, c] = leg_row(a_inv, leg, j, tau_pd, env, M)
        else:
            tau_cmd[env, c] = actions[env, c] * action_scale[c]
    # 3. error model (motor error from the previously applied torque: no algebraic loop)
    error_stage(env, leg, M, a_invT, m_pos, m_target, q, tau_prev, lam, K[env], r_m, stage, upstream,
                e1, e2, dtau_e, dtau)
    # 4. joint-space bounds
    for i in range(M):
        c = base + i
        args_qd = qd[env, c]
        tau_j_safe[env, c] = joint_bound(args_qd, dtau[env, c], k[c], p_limit[c], peak[c], w_max[c], eps[env],
                                         safe_mode, signed_delta)
        b_j_clip[env, c] = joint_bound(args_qd, dtau[env, c], k[c], p_limit[c], peak[c], w_max[c], eps[env],
                                       clip_mode, signed_delta)
    # 5. motor-space bound, clip, penalty, applied motor torque
    pen = float(0.0)
    for j in range(M):
        c = base + j
        b = motor_bound(b_j_clip, env, leg, j, M, abs_a_inv, a, row_abs_sum, peak_m[c], mapping)
        tau_m_bound[env, c] = b
        t = tau_cmd[env, c]
        pen += wp.max(wp.abs(t) - soft * b, 0.0)
        att = 1.0
        if apply_err != 0:
            att = 1.0 - lam[env, c]
        tau_m[env, c] = wp.clamp(t, -b, b) * strength[env, c] * att
    penalty[env, leg] = pen
    # 6. joint torques into the simulator
    for i in range(M):
        c = base + i
        tj = leg_row(a, leg, i, tau_m, env, M)
        tau_j[env, c] = tj
        joint_f[env, c] = tj
    for j in range(M):
        tau_prev[env, base + j] = tau_m[env, base + j]


@dataclass(frozen=True)
class ChainConfig:
    """How the chain is used (the robot's numbers come from ``ActuatorParams``).

    Attributes:
        model: "coupled" (A = diag(k) J_m2j, error model on) or "direct" (joint torques, A = I,
            no error model; the paper's baseline).
        control_type: "T" (actions are motor torques / action_scale) or "P" (motor-space PD targets).
        clip_mode: bound mode used to clip the command; None = the robot's bound mode;
            "static" = peak torque only (the paper's static baseline).
        elastic: simulated tendon stretch in the encoders: "none" (rigid), "stretch" (theta_m =
            A^T q + tau/(K r^2)), "residual" (only the stretch the nominal stiffness does not
            predict; non-zero under stiffness randomisation).
        apply_motor_error: apply the lambda attenuation to the torque the simulator receives.
        action_scale: per joint of one leg (rad for P, N*m for T).
        kp, kd: joint-space impedance per joint of one leg (N*m/rad, N*m*s/rad); the motors realise
            it through A^-1 (motor stiffness matrix A^-1 diag(kp) A^-T).
        default_q: joint positions the P targets are offsets from, rad: per joint of one leg (used for
            every leg) or one entry per joint of all legs (mirrored legs).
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
        if self.model not in ACTUATOR_MODELS:
            raise ValueError(f"actuator.model: expected one of {ACTUATOR_MODELS}, got {self.model!r}")
        if self.control_type not in CONTROL_TYPES:
            raise ValueError(f"control.control_type: expected 'P' or 'T', got {self.control_type!r}")
        if self.clip_mode is not None and self.clip_mode not in BOUND_MODE_IDS:
            raise ValueError(f"actuator.clip_mode: expected one of {sorted(BOUND_MODE_IDS)} or None, got {self.clip_mode!r}")
        if self.elastic not in ELASTIC_MODES:
            raise ValueError(f"actuator.elastic: expected one of {ELASTIC_MODES}, got {self.elastic!r}")


class ActuatorChain:
    """Device-side actuator chain for N envs of an L-legged robot (M joints per leg).

    Per-env parameters (``K``, ``lam``, ``eps``, ``strength``, ``compliance``) are device arrays the
    environment may overwrite for domain randomisation (``set_env_params``). After ``step`` the
    per-sample buffers in ``BUFFERS`` hold this substep's values, ``penalty`` (N, L) the soft-limit
    penalty per leg (N*m).
    """

    def __init__(self, params: ActuatorParams, cfg: ChainConfig, num_envs: int, num_legs: int = 2,
                 device: Any = None):
        self.params, self.cfg = params, cfg
        self.num_envs, self.num_legs = num_envs, num_legs
        self.M = params.joints_per_leg
        self.D = num_legs * self.M
        if len(cfg.default_q) not in (self.M, self.D):
            raise ValueError(f"default_q: expected {self.M} (one leg) or {self.D} (all joints) entries, "
                             f"got {len(cfg.default_q)}")
        for name in ("action_scale", "kp", "kd"):
            if len(getattr(cfg, name)) != self.M:
                raise ValueError(f"{name}: expected {self.M} entries (joints per leg), got {len(getattr(cfg, name))}")
        self.device = wp.get_device(device)
        coupled = cfg.model == "coupled"
        A = params.torque_map() if coupled else np.eye(self.M)
        self.transmission = Transmission(A, num_legs, self.device)
        k = params.k
        tile = lambda x: np.tile(np.asarray(x, dtype=np.float64), num_legs)
        dev = self.device
        f32 = lambda x: wp.array(np.asarray(x, dtype=np.float32), dtype=float, device=dev)
        i32 = lambda x: wp.array(np.asarray(x, dtype=np.int32), dtype=int, device=dev)
        self.action_scale = f32(tile(cfg.action_scale))
        self.q_default = f32(tile(cfg.default_q) if len(cfg.default_q) == self.M else np.asarray(cfg.default_q))
        self.kp = f32(tile(cfg.kp))
        self.kd = f32(tile(cfg.kd))
        self.r_m = f32(params.r_m)
        self.stage = i32(params.tendon_stage if coupled else np.zeros(self.M))
        self.upstream = i32(params.upstream if coupled else -np.ones(self.M))
        self.k = f32(tile(k))
        self.p_limit = f32(tile(params.power_limit))
        self.peak = f32(tile(params.peak_torque))
        self.w_max = f32(tile(params.max_speed))
        self.peak_m = f32(tile(params.peak_torque if coupled else k * params.peak_torque))
        self.safe_mode = BOUND_MODE_IDS[params.bound_mode]
        self.clip_mode = BOUND_MODE_IDS[cfg.clip_mode or params.bound_mode]
        self.signed = int(params.delta_sign == "signed")
        self.mapping = MAPPING_IDS[params.box_mapping]
        self.soft = float(params.soft_factor)
        self.apply_err = int(cfg.apply_motor_error and coupled)
        n, d = num_envs, self.D
        self.K = wp.full(n, float(params.K), dtype=float, device=dev)
        self.lam = f32(np.tile(tile(params.lam if coupled else np.zeros(self.M)), (n, 1)))
        self.eps = wp.full(n, float(params.epsilon), dtype=float, device=dev)
        self.strength = wp.ones((n, d), dtype=float, device=dev)
        self.compliance = wp.zeros((n, d), dtype=float, device=dev)
        self.tau_prev = wp.zeros((n, d), dtype=float, device=dev)
        self.m_meas = wp.zeros((n, d), dtype=float, device=dev)
        self.penalty = wp.zeros((n, num_legs), dtype=float, device=dev)
        self.buffers = {name: wp.zeros((n, d), dtype=float, device=dev) for name in BUFFERS}
        self.set_env_params()

    # ------------------------------------------------------------------ parameters
    def nominal_compliance(self, K: np.ndarray) -> np.ndarray:
        """Tendon compliance c (N, D) in rad/(N*m) for per-env stiffness K (N,) under cfg.elastic."""
        n = K.shape[0]
        r2 = np.tile(self.params.r_m**2, self.num_legs)
        tendon = np.tile(self.params.tendon_stage > 0, self.num_legs)
        if self.cfg.elastic == "none" or self.cfg.model == "direct":
            return np.zeros((n, self.D))
        with np.errstate(divide="ignore", invalid="ignore"):
            c = 1.0 / (K[:, None] * r2[None, :])
            if self.cfg.elastic == "residual":
                c = c - 1.0 / (self.params.K * r2[None, :])
        return np.where(tendon[None, :], c, 0.0)

    def set_env_params(self, K: np.ndarray | None = None, lam: np.ndarray | None = None,
                       eps: np.ndarray | None = None, strength: np.ndarray | None = None) -> None:
        """Overwrite per-env parameters from host arrays; None keeps the current value (call at set-up or
        reset, not inside step). K (N,) in N/m also sets the tendon compliance; lam, strength (N, D); eps (N,)."""
        n, d = self.num_envs, self.D

        def check(x: np.ndarray | None, name: str, shape: tuple[int, ...]) -> np.ndarray | None:
            if x is None:
                return None
            a = np.asarray(x, dtype=np.float64)
            if a.shape != shape or not np.all(np.isfinite(a)):
                raise ValueError(f"{name}: expected finite values of shape {shape}, got shape {a.shape}")
            return a

        Kn = check(K, "K", (n,))
        if Kn is None and not hasattr(self, "_K_host"):
            Kn = np.full(n, self.params.K)
        if Kn is not None:
            if np.any(Kn <= 0):
                raise ValueError("K: tendon stiffness must be > 0 N/m")
            self._K_host = Kn
            self.K.assign(Kn.astype(np.float32))
            self.compliance.assign(self.nominal_compliance(Kn).astype(np.float32))
        lam = check(lam, "lam", (n, d))
        if lam is not None:
            if np.any((lam < 0) | (lam >= 1)):
                raise ValueError("lam: motor attenuation must be in [0, 1)")
            self.lam.assign((lam if self.cfg.model == "coupled" else np.zeros_like(lam)).astype(np.float32))
        eps = check(eps, "eps", (n,))
        if eps is not None:
            if np.any(eps <= 0):
                raise ValueError("eps: must be > 0 rad/s")
            self.eps.assign(eps.astype(np.float32))
        strength = check(strength, "strength", (n, d))
        if strength is not None:
            self.strength.assign(strength.astype(np.float32))

    # ------------------------------------------------------------------ step
    def step(self, q: Any, qd: Any, actions: Any, joint_f: Any, m_meas: Any = None) -> None:
        """Run the chain once: reads q, qd (rad, rad/s), actions; writes joint_f (N*m).

        All arguments are (N, D) float32 ``wp.array`` views or torch tensors (strided views into
        the simulator state are fine). ``m_meas``: measured motor positions (rad) to use instead of
        the simulated encoders. Allocation- and sync-free: safe inside a CUDA graph.
        """
        n, d, dev = self.num_envs, self.D, self.device
        qa, qda, aa, fa = (as_warp(x, nm, (n, d), device=dev) for x, nm in
                           ((q, "q"), (qd, "qd"), (actions, "actions"), (joint_f, "joint_f")))
        mm = self.m_meas if m_meas is None else as_warp(m_meas, "m_meas", (n, d), device=dev)
        tr, b = self.transmission, self.buffers
        wp.launch(
            actuator_chain_kernel, dim=(n, self.num_legs),
            inputs=[qa, qda, aa, mm, int(m_meas is not None), tr.A, tr.A_inv, tr.A_T, tr.A_invT, tr.abs_A_inv,
                    tr.row_abs_sum, CONTROL_TYPES[self.cfg.control_type], self.action_scale, self.q_default,
                    self.kp, self.kd, self.K, self.lam, self.r_m, self.stage, self.upstream,
                    self.compliance, self.k, self.p_limit, self.peak, self.w_max, self.eps, self.safe_mode,
                    self.clip_mode, self.signed, self.mapping, self.peak_m, self.soft, self.strength,
                    self.apply_err, self.M, self.tau_prev],
            outputs=[*(b[name] for name in BUFFERS), fa, self.penalty],
            device=dev,
        )

    def reset(self, env_mask: Any = None) -> None:
        """Zero the actuator state (previous applied torque); all envs if ``env_mask`` is None."""
        if env_mask is None:
            self.tau_prev.zero_()
            return
        wp.launch(_zero_rows_kernel, dim=self.tau_prev.shape, inputs=[as_warp(env_mask, "env_mask", (self.num_envs,),
                  dtype=wp.int32, device=self.device)], outputs=[self.tau_prev], device=self.device)


@wp.kernel
def _zero_rows_kernel(mask: wp.array(dtype=int), x: wp.array2d(dtype=float)):
    env, c = wp.tid()
    if mask[env] != 0:
        x[env, c] = 0.0
