"""Hidden plant effects in the simulator: motor dead zone, Coulomb + viscous joint friction.

A "plant" is the training model plus effects the policy never saw (transfer tests). The kernel runs
after ``ActuatorChain.step`` in every substep, re-maps the chain's applied motor torques through the
dead zone and the transmission, subtracts joint friction and overwrites ``joint_f`` and the chain's
``tau_j`` buffer. Zero parameters reproduce the chain exactly. Reference: ``plant_effects_ref``.
Delay and tendon-stiffness errors of a plant use the env's action delay and per-env K instead.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import warp as wp

from legged_tendon.kernels._arrays import as_warp
from legged_tendon.kernels.funcs import leg_row
from legged_tendon.kernels.plant_effects_ref import COULOMB_VS
from legged_tendon.kernels.transmission import Transmission


@wp.kernel
def plant_kernel(tau_m: wp.array2d(dtype=float), qd: wp.array2d(dtype=float), a: wp.array3d(dtype=float),
                 deadband: wp.array(dtype=float), coulomb: wp.array(dtype=float), viscous: wp.array(dtype=float),
                 v_s: float, M: int, tau_dz: wp.array2d(dtype=float), tau_j: wp.array2d(dtype=float),
                 joint_f: wp.array2d(dtype=float)):
    env, leg = wp.tid()
    base = leg * M
    for j in range(M):
        c = base + j
        t = tau_m[env, c]
        tau_dz[env, c] = wp.sign(t) * wp.max(wp.abs(t) - deadband[c], 0.0)
    for i in range(M):
        c = base + i
        v = qd[env, c]
        tj = leg_row(a, leg, i, tau_dz, env, M) - coulomb[c] * wp.tanh(v / v_s) - viscous[c] * v
        tau_j[env, c] = tj
        joint_f[env, c] = tj


class PlantEffects:
    """Per-joint plant parameters (all legs' joints, (D,) arrays): deadband and Coulomb in N*m,
    viscous in N*m*s/rad. Raises ValueError for wrong sizes or negative values."""

    def __init__(self, transmission: Transmission, num_envs: int, deadband: Any, coulomb: Any, viscous: Any):
        d = transmission.dofs
        dev = transmission.device
        vals = {}
        for name, x in (("deadband", deadband), ("coulomb", coulomb), ("viscous", viscous)):
            arr = np.broadcast_to(np.asarray(x, dtype=np.float64), (d,)) if np.ndim(x) == 0 else np.asarray(x, float)
            if arr.shape != (d,) or np.any(arr < 0) or not np.all(np.isfinite(arr)):
                raise ValueError(f"plant.{name}: expected a non-negative scalar or {d} values, got {x!r}")
            vals[name] = wp.array(arr.astype(np.float32), dtype=float, device=dev)
        self.params_np = {k: v.numpy() for k, v in vals.items()}
        self.deadband, self.coulomb, self.viscous = vals["deadband"], vals["coulomb"], vals["viscous"]
        self.tr = transmission
        self.tau_dz = wp.zeros((num_envs, d), dtype=float, device=dev)
        self.num_envs = num_envs

    def step(self, tau_m: Any, qd: Any, tau_j: Any, joint_f: Any) -> None:
        """Overwrite tau_j and joint_f (N, D) with the plant's joint torques; graph-safe."""
        n, d, dev = self.num_envs, self.tr.dofs, self.tr.device
        args = [as_warp(x, nm, (n, d), device=dev) for x, nm in ((tau_m, "tau_m"), (qd, "qd"), (tau_j, "tau_j"),
                                                                 (joint_f, "joint_f"))]
        wp.launch(plant_kernel, dim=(n, self.tr.num_legs),
                  inputs=[args[0], args[1], self.tr.A, self.deadband, self.coulomb, self.viscous, COULOMB_VS, self.tr.M],
                  outputs=[self.tau_dz, args[2], args[3]], device=dev)
