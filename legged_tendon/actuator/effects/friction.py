"""Joint friction (stage "joint", joint columns): Coulomb + viscous and Stribeck."""

from __future__ import annotations

import numpy as np
import warp as wp

from legged_tendon.actuator.effects.base import SIGN_VELOCITY, Effect, Param, smooth_sign
from legged_tendon.actuator.effects.context import ChainCtx, wp_smooth_sign


@wp.func
def coulomb_viscous_wp(c: ChainCtx, env: int, leg: int, col: int, slot: int):
    v = c.qd[env, col]
    c.tau_j[env, col] = c.tau_j[env, col] - c.theta[env, slot, 0] * wp.tanh(v / c.theta[env, slot, 2]) \
        - c.theta[env, slot, 1] * v


@wp.func
def stribeck_wp(c: ChainCtx, env: int, leg: int, col: int, slot: int):
    v = c.qd[env, col]
    fc = c.theta[env, slot, 0]
    df = c.theta[env, slot, 1]
    vs = c.theta[env, slot, 2]
    b = c.theta[env, slot, 3]
    r = v / vs
    c.tau_j[env, col] = c.tau_j[env, col] - (fc + df * wp.exp(-(r * r))) * wp_smooth_sign(v) - b * v


class CoulombViscous(Effect):
    """Coulomb + viscous joint friction: tau_j' = tau_j - F_c sgn(qd) - b qd (sgn: regularised sign)."""

    name = "coulomb_viscous"
    title = "Coulomb + viscous friction"
    stages = ("joint",)
    index = "joint"
    params = (Param("F_c", "N*m", 0.0, 30.0, 0.0, ((1.0, 3.0),), doc="Coulomb friction torque"),
              Param("b", "N*m*s/rad", 0.0, 10.0, 0.0, ((0.2, 0.8),), doc="viscous coefficient"),
              Param("v_c", "rad/s", 0.005, 0.5, SIGN_VELOCITY, ((0.02, 0.08),), nuisance=True,
                    doc="width of the pre-sliding regime"))
    channels = ("tau_j",)
    description = ("Dry and viscous friction at the joint: tau_j' = tau_j - F_c tanh(qd / v_c) - b qd; v_c, the "
                   "velocity over which the friction switches sign (pre-sliding; real joints do not switch "
                   f"instantly), is fitted (default {SIGN_VELOCITY:g} rad/s).")
    excitation = "slow motion through zero velocity at several speeds"
    warp = {"joint": coulomb_viscous_wp}

    def apply(self, stage, sig, theta, joint, inputs):
        qd = inputs.qd[None, :, joint]
        sig.tau_j[:, :, joint] -= theta[:, 0][:, None] * np.tanh(qd / theta[:, 2][:, None]) + theta[:, 1][:, None] * qd


class Stribeck(Effect):
    """Stribeck friction: static friction above Coulomb decaying with speed, plus viscous."""

    name = "stribeck"
    title = "Stribeck friction"
    stages = ("joint",)
    index = "joint"
    params = (Param("F_c", "N*m", 0.0, 30.0, 0.0, ((0.8, 2.0),), doc="Coulomb friction torque"),
              Param("dF", "N*m", 0.0, 30.0, 0.0, ((2.0, 4.0),), doc="static minus Coulomb friction"),
              Param("v_s", "rad/s", 0.02, 2.0, 0.2, ((0.1, 0.25),), nuisance=True, doc="Stribeck velocity"),
              Param("b", "N*m*s/rad", 0.0, 10.0, 0.0, ((0.1, 0.5),), doc="viscous coefficient"))
    channels = ("tau_j",)
    description = ("Friction that is larger at low speed (break-away) than in sliding: tau_j' = tau_j - "
                   "[F_c + dF exp(-(qd / v_s)^2)] sgn(qd) - b qd, sgn(v) = tanh(v / "
                   f"{SIGN_VELOCITY:g} rad/s).")
    excitation = "very slow motion (below the Stribeck velocity) and fast motion"
    warp = {"joint": stribeck_wp}

    def apply(self, stage, sig, theta, joint, inputs):
        qd = inputs.qd[None, :, joint]
        fc, df, vs, b = (theta[:, i][:, None] for i in range(4))
        sig.tau_j[:, :, joint] -= (fc + df * np.exp(-((qd / vs) ** 2))) * smooth_sign(qd) + b * qd


@wp.func
def joint_spring_wp(c: ChainCtx, env: int, leg: int, col: int, slot: int):
    c.tau_j[env, col] = c.tau_j[env, col] - c.theta[env, slot, 0] * c.q[env, col]


class JointSpring(Effect):
    """Passive stiffness at a joint (cable harness, a tendon's parallel spring): tau_j' = tau_j - k_s q."""

    name = "joint_spring"
    title = "passive joint stiffness"
    stages = ("joint",)
    index = "joint"
    params = (Param("k_s", "N*m/rad", -100.0, 100.0, 0.0, ((-15.0, -4.0), (4.0, 15.0)),
                    doc="stiffness about the joint's zero angle"),)
    channels = ("tau_j",)
    description = ("Wiring, hoses or a parallel spring in the tendon path add a torque proportional to the joint "
                   "angle: tau_j' = tau_j - k_s q (negative k_s: a destabilising spring, e.g. gravity on an "
                   "unmodelled mass).")
    excitation = "large joint excursions held at low speed"
    warp = {"joint": joint_spring_wp}

    def apply(self, stage, sig, theta, joint, inputs):
        sig.tau_j[:, :, joint] -= theta[:, 0][:, None] * inputs.q[None, :, joint]
