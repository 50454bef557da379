"""Transmission effects (stage "transmission", joint columns): coupling error, asymmetric efficiency,
capstan (pulley) friction."""

from __future__ import annotations

import numpy as np
import warp as wp

from legged_tendon.actuator.effects.base import SIGN_VELOCITY, Effect, Param, smooth_sign
from legged_tendon.actuator.effects.context import ChainCtx, wp_smooth_sign


@wp.func
def coupling_error_transmission_wp(c: ChainCtx, env: int, leg: int, col: int, slot: int):
    """tau_j[r] += k_r sum_i dJ_i tau_m[coupled[i]] (col = r)."""
    base = leg * c.M
    s = float(0.0)
    for i in range(c.coupled.shape[0]):
        s += c.theta[env, slot, i] * c.tau_m[env, base + c.coupled[i]]
    c.tau_j[env, col] = c.tau_j[env, col] + c.k[col] * s


@wp.func
def coupling_error_encoder_wp(c: ChainCtx, env: int, leg: int, col: int, slot: int):
    """enc[coupled[i]] += k_r dJ_i q[r] (col = r)."""
    base = leg * c.M
    for i in range(c.coupled.shape[0]):
        m = base + c.coupled[i]
        c.enc[env, m] = c.enc[env, m] + c.k[col] * c.theta[env, slot, i] * c.q[env, col]


@wp.func
def asymmetric_efficiency_wp(c: ChainCtx, env: int, leg: int, col: int, slot: int):
    x = c.tau_j[env, col]
    w = 0.5 + 0.5 * wp_smooth_sign(c.qd[env, col] * wp.sign(x))
    mf = c.theta[env, slot, 0]
    mb = c.theta[env, slot, 1]
    c.tau_j[env, col] = x * (1.0 - w * mf + (1.0 - w) * (mb / (1.0 - mb)))


@wp.func
def capstan_friction_wp(c: ChainCtx, env: int, leg: int, col: int, slot: int):
    x = c.tau_j[env, col]
    c.tau_j[env, col] = x - c.theta[env, slot, 0] * wp.max(c.theta[env, slot, 1], wp.abs(x)) * wp_smooth_sign(
        c.qd[env, col])


class CouplingError(Effect):
    """Error of one row of the coupling matrix J_m2j: the joint receives (J + dJ) of the motor torques.

    The column is the coupled joint whose row is wrong. The kinematics change with it (power
    conjugacy): theta_m = (A + dA)^T q, so the motor encoders see dA^T q.
    """

    name = "coupling_error"
    title = "coupling-matrix error"
    stages = ("transmission", "encoder")
    index = "joint"
    params = tuple(Param(f"dJ_{i}", "1", -0.3, 0.3, 0.0, ((-0.1, -0.03), (0.03, 0.1)),
                         doc=f"change of J_m2j[row, coupled_joints[{i}]]") for i in range(3))
    channels = ("tau_j", "enc_err")
    excitation = "moving the coupled joints one at a time (the error scales with the other motors' torques)"
    warp = {"transmission": coupling_error_transmission_wp, "encoder": coupling_error_encoder_wp}
    description = ("The tendon routing differs from the coupling matrix of the parameter file: row r of the "
                   "coupling block becomes J[r] + dJ, so tau_j[r] gains k_r sum_i dJ_i tau_m[c_i] and the motor "
                   "encoders c_i read an extra k_r dJ_i q_r (theta_m = A^T q with the true A).")

    def applicable(self, inputs, joint):
        _, r = inputs.leg_of(joint)
        return r in inputs.coupled and len(inputs.coupled) == len(self.params)

    def apply(self, stage, sig, theta, joint, inputs):
        leg, _ = inputs.leg_of(joint)
        base = leg * inputs.M
        kr = inputs.k[joint]
        for i, cj in enumerate(inputs.coupled):
            d = kr * theta[:, i][:, None]
            if stage == "transmission":
                sig.tau_j[:, :, joint] += d * sig.tau_m[:, :, base + cj]
            else:
                sig.enc[:, :, base + cj] += d * inputs.q[None, :, joint]


    def absorb(self, theta, joint, inputs):
        _, r = inputs.leg_of(joint)
        return {"coupling_row": inputs.coupled.index(r), "dJ": np.asarray(theta, dtype=float).tolist()}


class AsymmetricEfficiency(Effect):
    """Different efficiency when the motor drives the joint and when the load back-drives the motor."""

    name = "asymmetric_efficiency"
    title = "asymmetric transmission efficiency"
    stages = ("transmission",)
    index = "joint"
    params = (Param("mu_f", "1", 0.0, 0.5, 0.0, ((0.12, 0.25),), doc="forward (driving) loss, eta_f = 1 - mu_f"),
              Param("mu_b", "1", 0.0, 0.5, 0.0, ((0.0, 0.04),), doc="backward loss, eta_b = 1 - mu_b"))
    channels = ("tau_j",)
    excitation = "driving and back-driving the joint (lifting and lowering a load)"
    warp = {"transmission": asymmetric_efficiency_wp}
    description = ("Power flowing from motor to joint (tau_j qd > 0) loses a fraction mu_f: tau_j' = (1 - mu_f) "
                   "tau_j; power flowing back (tau_j qd < 0) needs more joint torque for the same motor torque: "
                   "tau_j' = tau_j / (1 - mu_b). The switch is regularised: with w = (1 + sgn(qd sign(tau_j))) / 2, "
                   f"sgn(v) = tanh(v / {SIGN_VELOCITY:g} rad/s), tau_j' = tau_j (1 - w mu_f + (1 - w) mu_b / (1 - mu_b)).")

    def apply(self, stage, sig, theta, joint, inputs):
        x = sig.tau_j[:, :, joint]
        w = 0.5 + 0.5 * smooth_sign(inputs.qd[None, :, joint] * np.sign(x))
        mf = theta[:, 0][:, None]
        mb = theta[:, 1][:, None]
        sig.tau_j[:, :, joint] = x * (1.0 - w * mf + (1.0 - w) * (mb / (1.0 - mb)))



class CapstanFriction(Effect):
    """Pulley (capstan) friction of a pretensioned tendon: loss grows with the tension above pretension."""

    name = "capstan_friction"
    title = "capstan (pulley) friction"
    stages = ("transmission",)
    index = "joint"
    params = (Param("mu", "1", 0.0, 0.3, 0.0, ((0.05, 0.12),), doc="capstan loss factor (mu * wrap angle)"),
              Param("tau_pre", "N*m", 0.0, 60.0, 6.0, ((3.0, 8.0),), nuisance=True,
                    doc="joint torque equivalent of the cable pretension"))
    channels = ("tau_j",)
    excitation = "slow motion at several loads, in both directions"
    warp = {"transmission": capstan_friction_wp}
    description = ("Friction on the pulleys of a pretensioned tendon drive is proportional to the cable "
                   "tensions (capstan equation, small mu*beta): while both cables are taut the loss is set by "
                   "the pretension, above it by the load: tau_j' = tau_j - mu max(tau_pre, |tau_j|) sgn(qd), "
                   f"sgn(v) = tanh(v / {SIGN_VELOCITY:g} rad/s). Tendon joints only.")

    def applicable(self, inputs, joint):
        return bool(inputs.tendon[joint])

    def apply(self, stage, sig, theta, joint, inputs):
        x = sig.tau_j[:, :, joint]
        s = smooth_sign(inputs.qd[None, :, joint])
        mu = theta[:, 0][:, None]
        pre = theta[:, 1][:, None]
        sig.tau_j[:, :, joint] = x - mu * np.maximum(pre, np.abs(x)) * s
