"""Saturation effects (stage "motor", motor columns): current limit and torque-speed line."""

from __future__ import annotations

import numpy as np

from legged_tendon.sysid.effects.base import Effect, Evidence, Param
from legged_tendon.sysid.evidence import plane


def _plane_evidence(view, joint: int, cap: str) -> Evidence | None:
    if not view.has("tau_m"):
        return None
    r = view.r("tau_m", joint)
    w = view.x(view.inputs.w_m, joint)
    u = view.x(view.signals.u, joint)
    grid = plane(w, u, r)
    hi = np.abs(u) > 0.5 * np.max(np.abs(u))
    share = float(np.sum(r[hi] ** 2) / max(np.sum(r**2), 1e-300))
    text = (f"{100 * share:.0f} % of the tau_m[{view.inputs.joint_names[joint]}] residual energy sits at "
            f"|u| > half the largest command ({100 * hi.mean():.0f} % of the samples): the {cap} region "
            "of the (omega, tau) plane")
    return Evidence("residual share at high torque", share, text,
                    {"kind": "plane", **grid, "xlabel": "motor velocity (rad/s)",
                     "ylabel": "command after clip (N*m)", "zlabel": "mean residual tau_m (N*m)"})


class CurrentSaturation(Effect):
    """Current limit of the driver below the motor's peak torque: |u'| <= rho * tau_peak."""

    name = "current_saturation"
    title = "current saturation"
    stages = ("motor",)
    index = "motor"
    params = (Param("rho", "1", 0.2, 1.0, 1.0, ((0.45, 0.75),), doc="current limit / peak torque"),)
    screen = "profile"
    profile_param = "rho"
    channels = ("tau_m", "tau_j", "enc_err")
    description = ("The driver's current limit caps the motor torque at rho times the peak torque of the "
                   "parameter file: u' = clip(u, -rho tau_pk, rho tau_pk). rho = 1 is the nominal chain "
                   "(its clip bound never exceeds tau_pk).")

    def apply(self, stage, sig, theta, joint, inputs):
        cap = theta[:, 0][:, None] * inputs.peak_m[joint]
        x = sig.u[:, :, joint]
        sig.u[:, :, joint] = np.clip(x, -cap, cap)

    def signature(self, view, joint):
        return _plane_evidence(view, joint, "current-limit (high |tau|)")


class TorqueSpeedSaturation(Effect):
    """Back-EMF limit: in the driving quadrants |u'| <= tau_pk (1 - g |omega_m|)."""

    name = "torque_speed_saturation"
    title = "torque-speed saturation"
    stages = ("motor",)
    index = "motor"
    params = (Param("g", "s/rad", 0.0, 0.2, 0.0, ((0.06, 0.09),),
                    doc="inverse no-load speed 1/omega_0 of the torque-speed line"),)
    screen = "profile"
    profile_param = "g"
    channels = ("tau_m", "tau_j", "enc_err")
    description = ("The supply voltage limits the torque a motor can produce while it turns in the direction of "
                   "the torque: the DC-motor line from the peak torque at standstill to zero at the no-load "
                   "speed omega_0 = 1/g (below the parameter file's max_speed when the supply voltage is lower "
                   "than the motor's rating). Where u * omega_m > 0: u' = clip(u, +-tau_pk max(1 - g |omega_m|, 0)); "
                   "braking quadrants are not limited.")

    def apply(self, stage, sig, theta, joint, inputs):
        w = inputs.w_m[:, joint][None, :]
        x = sig.u[:, :, joint]
        cap = inputs.peak_m[joint] * np.maximum(1.0 - theta[:, 0][:, None] * np.abs(w), 0.0)
        driving = x * w > 0.0
        sig.u[:, :, joint] = np.where(driving, np.clip(x, -cap, cap), x)

    def signature(self, view, joint):
        return _plane_evidence(view, joint, "driving, high-speed")
