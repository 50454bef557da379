"""A user effect for the workbench: a joint torque that grows linearly with time (e.g. a seal or
bearing warming up, or a torque sensor's thermal drift): tau_j' = tau_j + rate * t, t = time since
the start of the log (workbench) or of the episode (simulator)."""

import numpy as np
import warp as wp

from legged_tendon.actuator.effects import Effect, Param, register_effect
from legged_tendon.actuator.effects.context import ChainCtx


@wp.func
def torque_drift_wp(c: ChainCtx, env: int, leg: int, col: int, slot: int):
    t = c.state[env, slot, 0]                      # time since the env's reset (zeroed on reset)
    c.tau_j[env, col] = c.tau_j[env, col] + c.theta[env, slot, 0] * t
    c.state[env, slot, 0] = t + c.dt


@register_effect
class TorqueDrift(Effect):
    name = "torque_drift"
    title = "torque drift"
    stages = ("joint",)                            # command | motor | transmission | joint | sensor | encoder
    index = "joint"                                # the column is a joint (joint side)
    params = (Param("rate", "N*m/s", -5.0, 5.0, 0.0, ((-0.5, -0.1), (0.1, 0.5)), doc="drift rate"),)
    channels = ("tau_j",)                          # outputs it changes
    description = "A joint torque that grows linearly with time: tau_j' = tau_j + rate * t."
    excitation = "a long log (the drift grows with time)"
    warp = {"joint": torque_drift_wp}              # the simulator's stage (optional)
    state_floats = 1                               # per-env state of the Warp stage: the time

    def apply(self, stage, sig, theta, joint, inputs):
        t = np.arange(inputs.T) * inputs.dt        # (T,) s since the log's first sample
        sig.tau_j[:, :, joint] += theta[:, 0][:, None] * t[None, :]
