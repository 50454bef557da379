"""Hidden plant effects in the simulator: motor dead zone, Coulomb + viscous joint friction.

A "plant" is the training model plus effects the policy never saw (transfer tests). The kernel runs
after ``ActuatorChain.step`` in every substep: it applies the dead zone to the chain's applied motor
torques (on the clipped command, i.e. with the band scaled by the chain's gain strength (1 - lambda);
the workbench's ``dead_zone`` effect), writes them back into the chain's ``tau_m`` buffer and its
previous-torque state (what the tendon stretches under next substep), maps them through the
transmission, subtracts joint friction (the workbench's ``coulomb_viscous``) and overwrites
``joint_f`` and the chain's ``tau_j`` buffer. Zero parameters reproduce the chain exactly.
Reference: ``plant_effects_ref`` (equations there). Delay and tendon-stiffness errors of a plant use
the env's action delay and per-env K instead.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import warp as wp

from legged_tendon.kernels._arrays import as_warp
from legged_tendon.kernels.funcs import leg_row
from legged_tendon.kernels.plant_effects_ref import SIGN_VELOCITY


@wp.kernel
def plant_kernel(tau_m: wp.array2d(dtype=float), qd: wp.array2d(dtype=float), a: wp.array3d(dtype=float),
                 deadband: wp.array(dtype=float), coulomb: wp.array(dtype=float), viscous: wp.array(dtype=float),
                 strength: wp.array2d(dtype=float), lam: wp.array2d(dtype=float), apply_err: int,
                 v_s: float, M: int, tau_prev: wp.array2d(dtype=float), tau_j: wp.array2d(dtype=float),
                 joint_f: wp.array2d(dtype=float)):
    env, leg = wp.tid()
    base = leg * M
    for j in range(M):
        c = base + j
        g = strength[env, c]
        if apply_err != 0:
            g = g * (1.0 - lam[env, c])
        t = tau_m[env, c]
        tz = wp.sign(t) * wp.max(wp.abs(t) - deadband[c] * g, 0.0)
        tau_m[env, c] = tz
        tau_prev[env, c] = tz
    for i in range(M):
        c = base + i
        v = qd[env, c]
        tj = leg_row(a, leg, i, tau_m, env, M) - coulomb[c] * wp.tanh(v / v_s) - viscous[c] * v
        tau_j[env, c] = tj
        joint_f[env, c] = tj


def per_joint(name: str, x: Any, d: int) -> np.ndarray:
    """A non-negative scalar (same for every joint) or ``d`` per-joint values as a (d,) float64 array;
    ValueError naming ``plant.<name>`` otherwise."""
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"plant.{name}: expected a non-negative scalar or {d} values, got {x!r}") from None
    if arr.ndim == 0:
        arr = np.full(d, float(arr))
    if arr.shape != (d,) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"plant.{name}: expected a non-negative scalar or {d} values, got {x!r}")
    return arr


class PlantEffects:
    """Plant effects on top of an ``ActuatorChain``.

    Args:
        chain: the env's actuator chain (its transmission, per-env strength and lambda, and its
            previous-torque state, which the dead-zoned torque replaces).
        deadband: motor-side dead-zone half width per motor, N*m (scalar or (D,)).
        coulomb: joint Coulomb friction, N*m (scalar or (D,)).
        viscous: joint viscous friction, N*m*s/rad (scalar or (D,)).

    Raises ValueError for wrong sizes, negative or non-finite values.
    """

    def __init__(self, chain: Any, deadband: Any, coulomb: Any, viscous: Any):
        self.chain = chain
        self.tr = chain.transmission
        d, dev = self.tr.dofs, self.tr.device
        self.params_np = {name: per_joint(name, x, d) for name, x in
                          (("deadband", deadband), ("coulomb", coulomb), ("viscous", viscous))}
        vals = {k: wp.array(v.astype(np.float32), dtype=float, device=dev) for k, v in self.params_np.items()}
        self.deadband, self.coulomb, self.viscous = vals["deadband"], vals["coulomb"], vals["viscous"]
        self.num_envs = int(chain.num_envs)

    def step(self, tau_m: Any, qd: Any, tau_j: Any, joint_f: Any) -> None:
        """Apply the plant after the chain: ``tau_m`` (N, D, N*m) is read and overwritten with the
        dead-zoned applied torques (also copied into the chain's previous-torque state); ``tau_j`` and
        ``joint_f`` (N, D) are overwritten with the plant's joint torques. Graph-safe."""
        n, d, dev = self.num_envs, self.tr.dofs, self.tr.device
        args = [as_warp(x, nm, (n, d), device=dev) for x, nm in ((tau_m, "tau_m"), (qd, "qd"), (tau_j, "tau_j"),
                                                                 (joint_f, "joint_f"))]
        ch = self.chain
        wp.launch(plant_kernel, dim=(n, self.tr.num_legs),
                  inputs=[args[0], args[1], self.tr.A, self.deadband, self.coulomb, self.viscous, ch.strength, ch.lam,
                          int(ch.apply_err), SIGN_VELOCITY, self.tr.M],
                  outputs=[ch.tau_prev, args[2], args[3]], device=dev)
