"""Transmission effects (stage "transmission", joint columns): coupling error, asymmetric efficiency,
capstan (pulley) friction."""

from __future__ import annotations

import numpy as np

from legged_tendon.sysid.effects.base import SIGN_VELOCITY, Effect, Evidence, Param, smooth_sign
from legged_tendon.sysid.evidence import binned, regress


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

    def signature(self, view, joint):
        if not view.has("tau_j"):
            return None
        inp = view.inputs
        leg, _ = inp.leg_of(joint)
        base = leg * inp.M
        r = view.r("tau_j", joint)
        cols = [view.x(view.signals.tau_m, base + cj) for cj in inp.coupled]
        coef = regress(r, cols) / inp.k[joint]
        names = [inp.joint_names[base + cj] for cj in inp.coupled]
        text = (f"tau_j[{inp.joint_names[joint]}] residual regressed on the coupled motor torques: dJ ~ "
                + ", ".join(f"{c:+.3f} ({n})" for c, n in zip(coef, names)))
        return Evidence("|dJ| (regression)", float(np.linalg.norm(coef)), text,
                        {"kind": "bars", "labels": names, "y": coef, "ylabel": "regression coefficient dJ"})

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

    def signature(self, view, joint):
        if not view.has("tau_j"):
            return None
        r = view.r("tau_j", joint)
        tau = view.x(view.signals.tau_j, joint)
        qd = view.x(view.inputs.qd, joint)
        drive = tau * qd > 0
        sf = float(regress(r[drive], [tau[drive]])[0]) if drive.sum() > 10 else 0.0
        sb = float(regress(r[~drive], [tau[~drive]])[0]) if (~drive).sum() > 10 else 0.0
        text = (f"tau_j[{view.inputs.joint_names[joint]}] residual / torque: {sf:+.3f} while driving, {sb:+.3f} "
                "while back-driven (efficiency loss: negative when driving)")
        bd, bb = binned(tau[drive], r[drive]), binned(tau[~drive], r[~drive])
        return Evidence("slope driving - slope back-driven", sf - sb, text,
                        {"kind": "binned2", "series": {"driving": bd, "back-driven": bb},
                         "xlabel": "joint torque (N*m)", "ylabel": "mean residual tau_j (N*m)"})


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

    def signature(self, view, joint):
        if not view.has("tau_j"):
            return None
        r = view.r("tau_j", joint)
        tau = view.x(view.signals.tau_j, joint)
        s = np.sign(view.x(view.inputs.qd, joint))
        b = binned(np.abs(tau), -r * s)
        slope = float(regress(-r * s, [np.abs(tau), np.ones_like(tau)])[0])
        text = (f"friction-like residual -r sign(qd) of tau_j[{view.inputs.joint_names[joint]}] grows with |tau_j| "
                f"(slope {slope:+.3f}; capstan friction gives a positive slope above the pretension)")
        return Evidence("slope of -r sign(qd) vs |tau|", slope, text,
                        {"kind": "binned", **b, "xlabel": "|joint torque| (N*m)",
                         "ylabel": "mean -residual sign(qd) (N*m)"})
