"""The simulator side of the whole-robot replay: N Newton worlds that all start from given states and
replay given commands through the actuator chain for k samples (multiple shooting).

One :class:`ShootingEngine` holds one :class:`~legged_tendon.sim.world.RobotWorlds` and one
:class:`~legged_tendon.kernels.chain.ActuatorChain` of ``num_envs`` worlds with per-world chain
parameters (one world = one (window, candidate) pair). ``run`` writes the start states, re-initialises
the solver for every world, sets the chain's previous applied torque, then for each of the k samples:
copies that sample's command into the chain's action buffer and advances one control step (substeps x
(chain -> optional joint friction -> physics)); the control step is a captured graph (CUDA graph, or a
Warp CPU graph) replayed k times. Trajectories stay on the device until the end of ``run``.

Joint friction (optional, per world): tau_j' = tau_j - F_c tanh(qd / SIGN_VELOCITY) - b qd (N*m), the
plant's ``coulomb_viscous`` law (``kernels.plant_effects_ref``) with per-world instead of per-joint-only
parameters; reference: :func:`joint_friction_ref`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import warp as wp

from legged_tendon.assets.actuator_params import ActuatorParams
from legged_tendon.kernels.chain import ActuatorChain, ChainConfig
from legged_tendon.kernels.plant_effects_ref import SIGN_VELOCITY
from legged_tendon.sim.world import RobotWorlds, SimSettings


@wp.kernel
def joint_friction_kernel(tau_j: wp.array2d(dtype=float), qd: wp.array2d(dtype=float),
                          coulomb: wp.array2d(dtype=float), viscous: wp.array2d(dtype=float), v_s: float,
                          joint_f: wp.array2d(dtype=float)):
    env, c = wp.tid()
    v = qd[env, c]
    joint_f[env, c] = tau_j[env, c] - coulomb[env, c] * wp.tanh(v / v_s) - viscous[env, c] * v


def joint_friction_ref(tau_j: np.ndarray, qd: np.ndarray, coulomb: np.ndarray, viscous: np.ndarray) -> np.ndarray:
    """NumPy reference of ``joint_friction_kernel``: joint torque after friction, (N, D) in N*m."""
    return tau_j - coulomb * np.tanh(qd / SIGN_VELOCITY) - viscous * qd


@dataclass(frozen=True)
class WorldParams:
    """Per-world chain and friction parameters (N = number of worlds, D joints).

    Attributes:
        K: (N,) tendon stiffness, N/m.
        lam: (N, D) motor attenuation lambda in [0, 1).
        eps: (N,) velocity regulariser of the torque bound, rad/s.
        strength: (N, D) motor strength factor.
        coulomb: (N, D) joint Coulomb friction, N*m.
        viscous: (N, D) joint viscous friction, N*m*s/rad.
    """

    K: np.ndarray
    lam: np.ndarray
    eps: np.ndarray
    strength: np.ndarray
    coulomb: np.ndarray
    viscous: np.ndarray

    @property
    def has_friction(self) -> bool:
        return bool(np.any(self.coulomb != 0) or np.any(self.viscous != 0))


class ShootingEngine:
    """``num_envs`` Newton worlds of one robot with the actuator chain in the loop.

    Args:
        mjcf: robot MJCF.
        default_joint_q: (D,) joint angles the worlds are built in, rad (overwritten by ``run``).
        base_height: base height the worlds are built at, m.
        params: actuator parameters of the chain.
        chain_cfg: how the chain maps the commands (P: joint targets in rad with action_scale 1 and
            default_q 0; T: motor torques in N*m with action_scale 1).
        settings: physics settings (dt = the log's sample period, substeps per sample).
        num_envs: number of worlds.
        friction: add the per-world joint-friction kernel after the chain.
        device: Warp device.
        use_graph: replay the control step from a captured graph.
    """

    def __init__(self, mjcf: str | Path, default_joint_q: np.ndarray, base_height: float, params: ActuatorParams,
                 chain_cfg: ChainConfig, settings: SimSettings, num_envs: int, friction: bool = False,
                 device: Any = None, use_graph: bool = True):
        if num_envs < 1:
            raise ValueError(f"num_envs: expected >= 1 worlds, got {num_envs}")
        self.num_envs = int(num_envs)
        self.friction = bool(friction)
        self.worlds = w = RobotWorlds(mjcf, self.num_envs, np.asarray(default_joint_q, dtype=np.float64),
                                      base_height, settings, device)
        self.device = w.device
        self.D = w.dofs
        self.coords = w.coords
        self.chain = ActuatorChain(params, chain_cfg, self.num_envs, self.D // params.joints_per_leg, self.device)
        n, d, dev = self.num_envs, self.D, self.device
        self.actions = wp.zeros((n, d), dtype=float, device=dev)
        self.coulomb = wp.zeros((n, d), dtype=float, device=dev)
        self.viscous = wp.zeros((n, d), dtype=float, device=dev)
        self.world_mask = wp.array(np.r_[np.ones(n, dtype=bool), False], dtype=wp.bool, device=dev)
        self._traj: tuple[wp.array, wp.array] | None = None
        self.graph = None
        self._step()  # warm-up: compiles the kernels and sizes the solver's buffers
        if use_graph and (self.device.is_cuda or settings.solver == "mujoco"):
            # on the CPU the capture also executes the step; run() re-initialises every world anyway
            with wp.ScopedCapture(device=self.device) as cap:
                self._step()
            self.graph = cap.graph

    def _actuate(self) -> None:
        w, ch = self.worlds, self.chain
        ch.step(w.q, w.qd, self.actions, w.joint_f)
        if self.friction:
            wp.launch(joint_friction_kernel, dim=(self.num_envs, self.D),
                      inputs=[ch.buffers["tau_j"], w.qd, self.coulomb, self.viscous, float(SIGN_VELOCITY)],
                      outputs=[w.joint_f], device=self.device)

    def _step(self) -> None:
        self.worlds.step(self._actuate)

    def set_params(self, p: WorldParams) -> None:
        """Per-world chain parameters and friction (host arrays, see :class:`WorldParams`)."""
        n, d = self.num_envs, self.D
        self.chain.set_env_params(K=p.K, lam=p.lam, eps=p.eps, strength=p.strength)
        for name, arr in (("coulomb", p.coulomb), ("viscous", p.viscous)):
            a = np.asarray(arr, dtype=np.float64)
            if a.shape != (n, d) or not np.all(np.isfinite(a)) or np.any(a < 0):
                raise ValueError(f"{name}: expected finite non-negative values of shape {(n, d)}, got shape {a.shape}")
            if np.any(a != 0) and not self.friction:
                raise ValueError(f"{name}: this engine was built without joint friction (friction=False)")
            getattr(self, name).assign(a.astype(np.float32))

    def run(self, joint_q0: np.ndarray, joint_qd0: np.ndarray, tau_prev0: np.ndarray, commands: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
        """Replay ``commands`` from the given start states.

        Args:
            joint_q0: (N, 7 + D) base position (m), quaternion xyzw, joint angles (rad).
            joint_qd0: (N, 6 + D) base linear (m/s, world) and angular (rad/s, world) velocity, joint
                velocities (rad/s).
            tau_prev0: (N, D) applied motor torque of the sample before the start, N*m (the chain's
                memory: error model and simulated encoders).
            commands: (k, N, D) per sample the chain's actions (P: joint targets, rad; T: motor
                torques, N*m).

        Returns:
            (joint_q, joint_qd) trajectories (k + 1, N, 7 + D) and (k + 1, N, 6 + D); index 0 is the
            state read back from the simulator after the reset.
        """
        n, d = self.num_envs, self.D
        cmd = np.asarray(commands, dtype=np.float32)
        if cmd.ndim != 3 or cmd.shape[1:] != (n, d) or cmd.shape[0] < 1:
            raise ValueError(f"commands: expected shape (k >= 1, {n}, {d}), got {cmd.shape}")
        for name, a, shape in (("joint_q0", joint_q0, (n, self.coords)), ("joint_qd0", joint_qd0, (n, 6 + d)),
                               ("tau_prev0", tau_prev0, (n, d))):
            if np.shape(a) != shape or not np.all(np.isfinite(a)):
                raise ValueError(f"{name}: expected finite values of shape {shape}, got shape {np.shape(a)}")
        k = cmd.shape[0]
        w, dev = self.worlds, self.device
        q0 = np.asarray(joint_q0, dtype=np.float64).copy()
        q0[:, 3:7] /= np.linalg.norm(q0[:, 3:7], axis=1, keepdims=True)
        w.joint_q.assign(q0.astype(np.float32))
        w.joint_qd.assign(np.asarray(joint_qd0, dtype=np.float32))
        w.reset_worlds(self.world_mask)
        self.chain.tau_prev.assign(np.asarray(tau_prev0, dtype=np.float32))
        cmd_dev = wp.array(cmd, dtype=float, device=dev)
        if self._traj is None or self._traj[0].shape[0] != k + 1:
            self._traj = (wp.zeros((k + 1, n, self.coords), dtype=float, device=dev),
                          wp.zeros((k + 1, n, 6 + d), dtype=float, device=dev))
        tq, tqd = self._traj
        wp.copy(tq[0], w.joint_q)
        wp.copy(tqd[0], w.joint_qd)
        for h in range(k):
            wp.copy(self.actions, cmd_dev[h])
            if self.graph is not None:
                wp.capture_launch(self.graph)
            else:
                self._step()
            wp.copy(tq[h + 1], w.joint_q)
            wp.copy(tqd[h + 1], w.joint_qd)
        return tq.numpy().astype(np.float64), tqd.numpy().astype(np.float64)
