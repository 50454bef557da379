"""The Warp backend of the actuator chain: one fused launch per chain step, one thread per (env, leg).

    actions -> [action stage: non-finite actions -> 0, action delay (whole control steps, per env)]
            -> encoders: enc = c(K) tau_prev + [encoder effects]; theta_m = A^T q + enc (or measured)
            -> motor command (T: motor torques; P: motor-space PD towards theta_t = A^T q_t, i.e.
               tau_m = A^-1 [kp (q_t - q_hat) - kd qd_hat] with q_hat = A^-T theta_m)
            -> [command effects] -> error model (e1, e2, dtau from the encoders and the previous torque)
            -> dynamic joint bound [tau_j,safe_lo, tau_j,safe] (metrics) and clip bound (task's mode) ->
               motor-space interval [tau_m,bound_lo, tau_m,bound]
            -> soft-limit penalty (on the unclipped command) -> clip -> [motor effects]
            -> tau_m_meas = s (1 - lambda) u (what the current sensor sees) -> [motor effects the current
               does not carry, on that torque: cogging, thermal derating]
            -> applied motor torque tau_m -> tau_j = A tau_m -> [transmission, joint
               effects] -> joint_f; joint-torque sensor tau_j_meas = tau_j + [sensor effects]

The kernel (``chain_kernel``) is generated for the spec's effect list and joints per leg (``wp.static``
unrolls each stage's effect calls and the loops over a leg's joints, whose signals stay in registers), so
effects that are absent cost nothing. Every per-env parameter (K, lambda, eps, strength, the
effects' theta) is a device array the owner may overwrite (domain randomisation, one candidate per
world in the workbench's Newton replay). Reference: ``numpy_chain.chain_step`` (nominal chain) and
the effects' NumPy stages; both are built from the same ``ActuatorSpec``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import warp as wp

from legged_tendon.actuator.chain_kernel import SHAFT, chain_kernel
from legged_tendon.actuator.effects.base import STAGES
from legged_tendon.actuator.effects.context import ChainCtx
from legged_tendon.actuator.modes import BOUND_MODE_IDS, CONTROL_TYPE_IDS, ELASTIC_IDS, MAPPING_IDS
from legged_tendon.actuator.spec import ActuatorSpec
from legged_tendon.kernels._arrays import as_warp
from legged_tendon.kernels.transmission import Transmission

wp.set_module_options({"enable_backward": False})  # no gradients are taken through these kernels

# per-sample buffers (N, D) the chain fills; names are the log channels' stems
# (bounds are intervals: tau_j_safe, b_j_clip, tau_m_bound the upper ends, *_lo the signed lower ends; = -upper in
# the symmetric bound modes)
BUFFERS = ("q_meas", "qd_meas", "q_target", "tau_pd", "m_pos", "m_vel", "m_target", "enc", "e1", "e2", "dtau_e", "dtau", "tau_cmd",
           "u", "tau_j_safe", "tau_j_safe_lo", "b_j_clip", "b_j_clip_lo", "tau_m_bound", "tau_m_bound_lo", "tau_m",
           "tau_m_meas", "tau_j", "tau_j_meas", "tau_m_enc")
# "tau_m": the applied motor torque (drives the joints); "tau_m_meas": what the motor's current sensor sees (the
# applied torque without the motor effects the current does not carry: Effect.current_sensed)


@wp.kernel
def action_stage_kernel(actions: wp.array2d(dtype=float), delay: wp.array(dtype=int), hist: wp.array3d(dtype=float),
                        ptr: wp.array(dtype=int), out: wp.array2d(dtype=float), nonfinite: wp.array(dtype=int)):
    """Once per control step: non-finite actions -> 0 (counted), then the per-env action delay (steps)."""
    env = wp.tid()
    H = hist.shape[1]
    p = ptr[env]
    bad = int(0)
    for c in range(actions.shape[1]):
        a = actions[env, c]
        if not wp.isfinite(a):
            a = 0.0
            bad += 1
        hist[env, p, c] = a
    d = wp.clamp(delay[env], 0, H - 1)
    r = (p - d + H) % H
    for c in range(actions.shape[1]):
        out[env, c] = hist[env, r, c]
    ptr[env] = (p + 1) % H
    nonfinite[env] = bad


@wp.kernel
def _reset_kernel(mask: wp.array(dtype=int), tau_prev: wp.array2d(dtype=float), state: wp.array3d(dtype=float),
                  hist: wp.array3d(dtype=float), ptr: wp.array(dtype=int)):
    env = wp.tid()
    if mask[env] == 0:
        return
    for c in range(tau_prev.shape[1]):
        tau_prev[env, c] = 0.0
    for s in range(state.shape[1]):
        for h in range(state.shape[2]):
            state[env, s, h] = 0.0
    for t in range(hist.shape[1]):
        for c in range(hist.shape[2]):
            hist[env, t, c] = 0.0
    ptr[env] = 0


def _layout(spec: ActuatorSpec) -> dict[str, tuple[tuple[Any, int, int], ...]]:
    """stage -> ((Warp function, column, slot), ...) in the spec's effect order."""
    out: dict[str, list] = {s: [] for s in (*STAGES, SHAFT)}
    for slot, inst in enumerate(spec.effects):
        if not inst.effect.simulatable():
            raise ValueError(f"effect {inst.name!r} has no Warp stage: the workbench can fit it, the simulator cannot "
                             "run it (give the effect class a 'warp' table, see docs/workbench.md)")
        for stage in inst.effect.stages:
            key = SHAFT if stage == "motor" and not inst.effect.current_sensed else stage
            out[key].append((inst.effect.warp[stage], int(inst.joint), slot))
    return {s: tuple(v) for s, v in out.items()}


class WarpChain:
    """Device-side actuator chain of an ``ActuatorSpec`` for N envs.

    Args:
        spec: the actuator spec (effects included).
        num_envs: number of envs (worlds).
        device: Warp device.
        dt: chain step, s (the physics substep: effects with dynamics, e.g. a delay, integrate with it).
        max_action_delay: longest action delay in control steps (sizes the action history).

    Per-env parameters (device arrays the owner may overwrite, e.g. for domain randomisation): ``K``
    (N,) N/m, ``lam`` (N, D), ``eps`` (N,) rad/s, ``strength`` (N, D), ``theta`` (N, S, P) the effects'
    parameters (S effects, P parameters; unused entries 0), ``action_delay`` (N,) control steps. After
    ``step`` the buffers in ``BUFFERS`` hold this step's values, ``penalty`` (N, L) the soft-limit
    penalty per leg (N*m); ``nonfinite_actions`` (N,) counts the non-finite actions the last
    ``action_stage`` replaced by 0.
    """

    def __init__(self, spec: ActuatorSpec, num_envs: int, device: Any = None, dt: float = 0.005,
                 max_action_delay: int = 0):
        if num_envs < 1:
            raise ValueError(f"num_envs: expected >= 1, got {num_envs}")
        if not dt > 0:
            raise ValueError(f"dt: expected a chain step > 0 s, got {dt}")
        self.spec, self.num_envs, self.dt = spec, int(num_envs), float(dt)
        self.num_legs, self.M, self.D = spec.num_legs, spec.M, spec.D
        self.device = dev = wp.get_device(device)
        self.transmission = Transmission(spec.A, spec.num_legs, dev)
        self._kernel = chain_kernel(_layout(spec), spec.M)
        n, d = self.num_envs, self.D
        f32 = lambda x: wp.array(np.ascontiguousarray(x, dtype=np.float32), dtype=float, device=dev)
        i32 = lambda x: wp.array(np.ascontiguousarray(x, dtype=np.int32), dtype=int, device=dev)
        self.action_scale, self.q_default = f32(spec.action_scale), f32(spec.q_default)
        self.kp, self.kd = f32(spec.kp), f32(spec.kd)
        self.stage, self.upstream = i32(spec.stage), i32(spec.upstream)
        self.k, self.p_limit, self.peak, self.w_max = f32(spec.k), f32(spec.p_limit), f32(spec.peak), f32(spec.w_max)
        self.peak_m, self.r_m = f32(spec.peak_m), f32(spec.r_m)
        self.coupled = i32(spec.coupled if spec.coupled else [0])
        self.K = wp.full(n, spec.K, dtype=float, device=dev)
        self.lam = f32(np.tile(spec.lam, (n, 1)))
        self.eps = wp.full(n, spec.eps, dtype=float, device=dev)
        self.strength = f32(np.tile(spec.strength, (n, 1)))
        S = max(1, len(spec.effects))
        P = max([len(inst.effect.params) for inst in spec.effects] + [1])
        H = max([inst.effect.state_size(self.dt) for inst in spec.effects] + [1])
        th = np.zeros((S, P))
        for slot, inst in enumerate(spec.effects):
            th[slot, : len(inst.theta)] = inst.theta
        self.theta = f32(np.tile(th[None], (n, 1, 1)))
        self.state = wp.zeros((n, S, H), dtype=float, device=dev)
        self.tau_prev = wp.zeros((n, d), dtype=float, device=dev)
        self.m_meas = wp.zeros((n, d), dtype=float, device=dev)
        self.penalty = wp.zeros((n, spec.num_legs), dtype=float, device=dev)
        self.buffers = {name: wp.zeros((n, d), dtype=float, device=dev) for name in BUFFERS}
        self.action_delay = wp.zeros(n, dtype=int, device=dev)
        self.action_hist = wp.zeros((n, int(max_action_delay) + 1, d), dtype=float, device=dev)
        self.action_ptr = wp.zeros(n, dtype=int, device=dev)
        self.delayed_actions = wp.zeros((n, d), dtype=float, device=dev)
        self.nonfinite_actions = wp.zeros(n, dtype=int, device=dev)
        self._ctx_key: tuple | None = None
        self._ctx: ChainCtx | None = None

    # ------------------------------------------------------------------ parameters
    def set_env_params(self, K: np.ndarray | None = None, lam: np.ndarray | None = None,
                       eps: np.ndarray | None = None, strength: np.ndarray | None = None,
                       theta: np.ndarray | None = None) -> None:
        """Overwrite per-env parameters from host arrays (None keeps the current value; call at set-up or
        reset, not inside a captured step). K (N,) N/m, lam and strength (N, D), eps (N,) rad/s, theta
        (N, S, P). ValueError names a bad one."""
        n, d = self.num_envs, self.D

        def check(x: np.ndarray | None, name: str, shape: tuple[int, ...]) -> np.ndarray | None:
            if x is None:
                return None
            a = np.asarray(x, dtype=np.float64)
            if a.shape != shape or not np.all(np.isfinite(a)):
                raise ValueError(f"{name}: expected finite values of shape {shape}, got shape {a.shape}")
            return a

        if (Kn := check(K, "K", (n,))) is not None:
            if np.any(Kn <= 0):
                raise ValueError("K: tendon stiffness must be > 0 N/m")
            self.K.assign(Kn.astype(np.float32))
        if (lm := check(lam, "lam", (n, d))) is not None:
            if np.any((lm < 0) | (lm >= 1)):
                raise ValueError("lam: motor attenuation must be in [0, 1)")
            self.lam.assign((lm if self.spec.coupled_model else np.zeros_like(lm)).astype(np.float32))
        if (ep := check(eps, "eps", (n,))) is not None:
            if np.any(ep <= 0):
                raise ValueError("eps: must be > 0 rad/s")
            self.eps.assign(ep.astype(np.float32))
        if (st := check(strength, "strength", (n, d))) is not None:
            self.strength.assign(st.astype(np.float32))
        if (th := check(theta, "theta", tuple(self.theta.shape))) is not None:
            for slot, inst in enumerate(self.spec.effects):
                for c in range(n):
                    inst.effect.to_vector(th[c, slot, : len(inst.effect.params)])  # bounds check, one-line error
            self.theta.assign(th.astype(np.float32))

    # ------------------------------------------------------------------ step
    def _context(self, q: wp.array, qd: wp.array) -> ChainCtx:
        key = (q.ptr, qd.ptr, q.strides, qd.strides)
        if self._ctx is None or self._ctx_key != key:
            b, tr, spec = self.buffers, self.transmission, self.spec
            c = ChainCtx()
            c.q, c.q_meas, c.qd, c.w_m, c.u = q, b["q_meas"], qd, b["m_vel"], b["u"]
            c.tau_m, c.tau_prev, c.tau_j, c.tau_j_meas, c.enc = b["tau_m"], self.tau_prev, b["tau_j"], b["tau_j_meas"], b["enc"]
            c.tau_m_meas = b["tau_m_meas"]
            c.theta, c.state, c.A = self.theta, self.state, tr.A
            c.k, c.r_m, c.peak_m, c.coupled = self.k, self.r_m, self.peak_m, self.coupled
            c.K0, c.dt, c.M = float(spec.K), float(self.dt), int(self.M)
            self._ctx, self._ctx_key = c, key
        return self._ctx

    def action_stage(self, actions: Any) -> wp.array:
        """Once per control step: non-finite actions -> 0 (counted in ``nonfinite_actions``), then each env's
        action delay; returns ``delayed_actions`` (what ``step`` should be given). Graph-safe."""
        n, d = self.num_envs, self.D
        a = as_warp(actions, "actions", (n, d), device=self.device)
        wp.launch(action_stage_kernel, dim=n, inputs=[a, self.action_delay, self.action_hist, self.action_ptr],
                  outputs=[self.delayed_actions, self.nonfinite_actions], device=self.device)
        return self.delayed_actions

    def step(self, q: Any, qd: Any, actions: Any, joint_f: Any, m_meas: Any = None) -> None:
        """Run the chain once: reads q, qd (rad, rad/s), actions; writes joint_f (N*m) and the buffers.

        All arguments are (N, D) float32 ``wp.array`` views or torch tensors (strided views into the
        simulator state are fine). ``m_meas``: measured motor positions (rad) instead of the simulated
        encoders. Allocation- and sync-free: safe inside a CUDA graph.
        """
        n, d, dev, spec = self.num_envs, self.D, self.device, self.spec
        qa, qda, aa, fa = (as_warp(x, nm, (n, d), device=dev) for x, nm in
                           ((q, "q"), (qd, "qd"), (actions, "actions"), (joint_f, "joint_f")))
        mm = self.m_meas if m_meas is None else as_warp(m_meas, "m_meas", (n, d), device=dev)
        tr, b = self.transmission, self.buffers
        wp.launch(
            self._kernel, dim=(n, self.num_legs),
            inputs=[self._context(qa, qda), aa, mm, int(m_meas is not None), tr.A_inv, tr.A_T, tr.A_invT,
                    tr.row_abs_sum, CONTROL_TYPE_IDS[spec.use.control_type], self.action_scale,
                    self.q_default, self.kp, self.kd, self.K, self.lam, self.stage, self.upstream,
                    ELASTIC_IDS[spec.use.elastic], self.k, self.p_limit, self.peak, self.w_max, self.eps,
                    BOUND_MODE_IDS[spec.safe_mode], BOUND_MODE_IDS[spec.clip_mode], int(spec.signed_delta),
                    MAPPING_IDS[spec.mapping], float(spec.soft), self.strength, int(spec.apply_err)],
            outputs=[b["qd_meas"], b["q_target"], b["tau_pd"], b["m_pos"], b["m_target"], b["e1"], b["e2"], b["dtau_e"], b["dtau"],
                     b["tau_cmd"], b["tau_j_safe"], b["tau_j_safe_lo"], b["b_j_clip"], b["b_j_clip_lo"], b["tau_m_bound"],
                     b["tau_m_bound_lo"], fa, self.penalty, b["tau_m_enc"]],
            device=dev,
        )

    def reset(self, env_mask: Any = None) -> None:
        """Zero the chain's memory (previous torque, effect states, action history) of the masked envs (int32
        (N,), nonzero = reset); all envs if None."""
        if env_mask is None:
            for a in (self.tau_prev, self.state, self.action_hist, self.action_ptr):
                a.zero_()
            return
        m = as_warp(env_mask, "env_mask", (self.num_envs,), dtype=wp.int32, device=self.device)
        wp.launch(_reset_kernel, dim=self.num_envs, inputs=[m],
                  outputs=[self.tau_prev, self.state, self.action_hist, self.action_ptr], device=self.device)
