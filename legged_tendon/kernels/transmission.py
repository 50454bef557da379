"""Tendon transmission as Warp kernels: motor <-> joint torques, positions and velocities.

``Transmission`` holds the per-leg matrices A = diag(k) J_m2j, A^-1, A^T and A^-T on a device and
maps (N, L*M) batches with one kernel launch (one thread per env and leg). See
``transmission_ref`` for the conventions; inputs may be ``wp.array`` or ``torch.Tensor``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import warp as wp

from legged_tendon.kernels._arrays import as_warp, out_or_new
from legged_tendon.kernels.funcs import leg_row
from legged_tendon.kernels.transmission_ref import check_invertible, leg_stack

wp.set_module_options({"enable_backward": False})  # no gradients are taken through these kernels


@wp.kernel
def leg_matvec_kernel(mat: wp.array3d(dtype=float), x: wp.array2d(dtype=float), M: int,
                      y: wp.array2d(dtype=float)):
    """y[e, leg] = mat[leg] @ x[e, leg]."""
    env, leg = wp.tid()
    for i in range(M):
        y[env, leg * M + i] = leg_row(mat, leg, i, x, env, M)


class Transmission:
    """Batched motor <-> joint maps of an L-legged robot with M joints per leg.

    Args:
        A: motor-to-joint torque map, (M, M) for all legs or (L, M, M); singular or
            ill-conditioned matrices raise ValueError.
        num_legs: L.
        device: Warp device ("cpu", "cuda:0", ...).
    """

    def __init__(self, A: np.ndarray, num_legs: int = 2, device: Any = None):
        stack = np.array(leg_stack(A, num_legs), dtype=np.float64)
        check_invertible(stack, "transmission matrix A")
        self.num_legs = num_legs
        self.M = stack.shape[-1]
        self.dofs = num_legs * self.M
        self.device = wp.get_device(device)
        inv = np.linalg.inv(stack)
        f32 = lambda m: wp.array(np.ascontiguousarray(m, dtype=np.float32), dtype=float, device=self.device)
        self.A_np = stack
        self.A = f32(stack)
        self.A_inv = f32(inv)
        self.A_T = f32(np.swapaxes(stack, -1, -2))
        self.A_invT = f32(np.swapaxes(inv, -1, -2))
        self.abs_A_inv = f32(np.abs(inv))
        self.row_abs_sum = f32(np.abs(stack).sum(axis=-1))

    def _apply(self, mat: wp.array, x: Any, out: Any, name: str) -> wp.array:
        xa = as_warp(x, name, (None, self.dofs), device=self.device)
        n = xa.shape[0]
        ya = out_or_new(out, "out", (n, self.dofs), self.device)
        wp.launch(leg_matvec_kernel, dim=(n, self.num_legs), inputs=[mat, xa, self.M], outputs=[ya],
                  device=self.device)
        return ya

    def motor_to_joint_torque(self, tau_m: Any, out: Any = None) -> wp.array:
        """tau_j = A tau_m, N*m."""
        return self._apply(self.A, tau_m, out, "tau_m")

    def joint_to_motor_torque(self, tau_j: Any, out: Any = None) -> wp.array:
        """tau_m = A^-1 tau_j, N*m."""
        return self._apply(self.A_inv, tau_j, out, "tau_j")

    def joint_to_motor_pos(self, q: Any, out: Any = None) -> wp.array:
        """theta_m = A^T q (rad; also rad/s for velocities)."""
        return self._apply(self.A_T, q, out, "q")

    def motor_to_joint_pos(self, theta_m: Any, out: Any = None) -> wp.array:
        """q = A^-T theta_m (rad; also rad/s for velocities)."""
        return self._apply(self.A_invT, theta_m, out, "theta_m")

    joint_to_motor_vel = joint_to_motor_pos
    motor_to_joint_vel = motor_to_joint_pos
