"""The simulator side of the whole-robot replay: N Newton worlds that all start from given states and
replay given commands through the actuator chain for k samples (multiple shooting).

One :class:`ShootingEngine` holds one :class:`~legged_tendon.sim.world.RobotWorlds` and one
:class:`~legged_tendon.actuator.warp_chain.WarpChain` (the simulator's chain, effects included) of
``num_envs`` worlds with per-world chain parameters (one world = one (window, candidate) pair). ``run``
writes the start states, re-initialises the solver for every world, resets the chain's memory and sets
its previous applied torque, then for each of the k samples: copies that sample's command into the
chain's action buffer and advances one control step (substeps x (chain -> physics)); the control step
is a captured graph (CUDA graph, or a Warp CPU graph) replayed k times. Trajectories stay on the
device until the end of ``run``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import warp as wp

from legged_tendon.actuator.spec import ActuatorSpec
from legged_tendon.actuator.warp_chain import WarpChain
from legged_tendon.sim.world import RobotWorlds, SimSettings


@dataclass(frozen=True)
class WorldParams:
    """Per-world chain parameters (N worlds, D joints, the spec's S effects with P parameters each).

    Attributes:
        K: (N,) tendon stiffness, N/m.
        lam: (N, D) motor attenuation lambda in [0, 1).
        eps: (N,) velocity regulariser of the torque bound, rad/s.
        strength: (N, D) motor strength factor.
        theta: (N, S, P) effect parameters (the chain's layout).
    """

    K: np.ndarray
    lam: np.ndarray
    eps: np.ndarray
    strength: np.ndarray
    theta: np.ndarray


class ShootingEngine:
    """``num_envs`` Newton worlds of one robot with the actuator chain in the loop.

    Args:
        mjcf: robot MJCF.
        default_joint_q: (D,) joint angles the worlds are built in, rad (overwritten by ``run``).
        base_height: base height the worlds are built at, m.
        spec: the actuator spec (how the chain maps the commands: P with action_scale 1 and default_q
            0 takes joint targets in rad, T with action_scale 1 takes motor torques in N*m; its effects
            are simulated with per-world parameters).
        settings: physics settings (control_dt = the log's sample period, substeps per sample).
        num_envs: number of worlds.
        device: Warp device.
        use_graph: replay the control step from a captured graph.
    """

    def __init__(self, mjcf: str | Path, default_joint_q: np.ndarray, base_height: float, spec: ActuatorSpec,
                 settings: SimSettings, num_envs: int, device: Any = None, use_graph: bool = True):
        if num_envs < 1:
            raise ValueError(f"num_envs: expected >= 1 worlds, got {num_envs}")
        self.num_envs = int(num_envs)
        self.spec = spec
        self.worlds = w = RobotWorlds(mjcf, self.num_envs, np.asarray(default_joint_q, dtype=np.float64),
                                      base_height, settings, device)
        self.device = w.device
        self.D = w.dofs
        self.coords = w.coords
        self.chain = WarpChain(spec, self.num_envs, self.device, dt=settings.physics_dt)
        n, d, dev = self.num_envs, self.D, self.device
        self.actions = wp.zeros((n, d), dtype=float, device=dev)
        self.world_mask = wp.array(np.r_[np.ones(n, dtype=bool), False], dtype=wp.bool, device=dev)
        self._traj: tuple[wp.array, wp.array] | None = None
        self.graph = None
        self._step()  # warm-up: compiles the kernels and sizes the solver's buffers
        if use_graph and (self.device.is_cuda or settings.solver == "mujoco"):
            # on the CPU the capture also executes the step; run() re-initialises every world anyway
            with wp.ScopedCapture(device=self.device) as cap:
                self._step()
            self.graph = cap.graph

    def _step(self) -> None:
        w, ch = self.worlds, self.chain
        w.step(lambda: ch.step(w.q, w.qd, self.actions, w.joint_f))

    def set_params(self, p: WorldParams) -> None:
        """Per-world chain parameters (host arrays, see :class:`WorldParams`); ValueError names a bad one."""
        self.chain.set_env_params(K=p.K, lam=p.lam, eps=p.eps, strength=p.strength, theta=p.theta)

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
        self.chain.reset()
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
