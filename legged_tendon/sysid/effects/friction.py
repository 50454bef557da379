"""Joint friction (stage "joint", joint columns): Coulomb + viscous and Stribeck."""

from __future__ import annotations

import numpy as np

from legged_tendon.sysid.effects.base import SIGN_VELOCITY, Effect, Evidence, Param, smooth_sign
from legged_tendon.sysid.evidence import binned, corr, symmetric_log_edges


def _velocity_evidence(view, joint: int, stat: str) -> Evidence | None:
    if not view.has("tau_j"):
        return None
    r = view.r("tau_j", joint)
    qd = view.x(view.inputs.qd, joint)
    rho = corr(r, np.sign(qd))
    b = binned(qd, r, edges=symmetric_log_edges(qd))
    text = (f"tau_j[{view.inputs.joint_names[joint]}] residual vs joint velocity: corr(r, sign(qd)) = {rho:+.2f} "
            f"({stat})")
    return Evidence("corr(r, sign(qd))", rho, text,
                    {"kind": "binned", **b, "xlabel": "joint velocity (rad/s)", "ylabel": "mean residual tau_j (N*m)",
                     "xscale": "symlog"})


class CoulombViscous(Effect):
    """Coulomb + viscous joint friction: tau_j' = tau_j - F_c sgn(qd) - b qd (sgn: regularised sign)."""

    name = "coulomb_viscous"
    title = "Coulomb + viscous friction"
    stages = ("joint",)
    index = "joint"
    params = (Param("F_c", "N*m", 0.0, 30.0, 0.0, ((1.0, 3.0),), doc="Coulomb friction torque"),
              Param("b", "N*m*s/rad", 0.0, 10.0, 0.0, ((0.2, 0.8),), doc="viscous coefficient"))
    channels = ("tau_j",)
    description = ("Dry and viscous friction at the joint: tau_j' = tau_j - F_c sgn(qd) - b qd, "
                   f"sgn(v) = tanh(v / {SIGN_VELOCITY:g} rad/s).")

    def apply(self, stage, sig, theta, joint, inputs):
        qd = inputs.qd[None, :, joint]
        sig.tau_j[:, :, joint] -= theta[:, 0][:, None] * smooth_sign(qd) + theta[:, 1][:, None] * qd

    def signature(self, view, joint):
        return _velocity_evidence(view, joint, "Coulomb friction gives a negative step at qd = 0")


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

    def apply(self, stage, sig, theta, joint, inputs):
        qd = inputs.qd[None, :, joint]
        fc, df, vs, b = (theta[:, i][:, None] for i in range(4))
        sig.tau_j[:, :, joint] -= (fc + df * np.exp(-((qd / vs) ** 2))) * smooth_sign(qd) + b * qd

    def signature(self, view, joint):
        return _velocity_evidence(view, joint, "a Stribeck bump is a residual peak at low |qd|")
