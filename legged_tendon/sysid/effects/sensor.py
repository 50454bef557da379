"""Sensor effects (stage "sensor", joint columns): joint-torque sensor offset and scale."""

from __future__ import annotations

import numpy as np

from legged_tendon.sysid.effects.base import Effect, Evidence, Param
from legged_tendon.sysid.evidence import binned, regress


class SensorOffsetScale(Effect):
    """Offset and scale error of the joint-torque sensor: y = (1 + s) tau_j + o."""

    name = "sensor_offset_scale"
    title = "sensor offset / scale"
    stages = ("sensor",)
    index = "joint"
    params = (Param("scale", "1", -0.5, 0.5, 0.0, ((-0.12, -0.05), (0.05, 0.12)), doc="relative scale error"),
              Param("offset", "N*m", -20.0, 20.0, 0.0, ((-2.0, -0.5), (0.5, 2.0)), doc="offset"))
    channels = ("tau_j",)
    description = "The joint-torque sensor reads y = (1 + scale) tau_j + offset."

    def apply(self, stage, sig, theta, joint, inputs):
        x = sig.tau_j_meas[:, :, joint]
        sig.tau_j_meas[:, :, joint] = (1.0 + theta[:, 0][:, None]) * x + theta[:, 1][:, None]

    def signature(self, view, joint):
        if not view.has("tau_j"):
            return None
        r = view.r("tau_j", joint)
        tau = view.x(view.signals.tau_j_meas, joint)
        slope, icpt = regress(r, [tau, np.ones_like(tau)])
        text = (f"tau_j[{view.inputs.joint_names[joint]}] residual is affine in the torque: slope {slope:+.3f}, "
                f"offset {icpt:+.3g} N*m")
        return Evidence("|slope| + |offset|/rms(tau)", float(abs(slope) + abs(icpt) / (np.std(tau) or 1.0)), text,
                        {"kind": "binned", **binned(tau, r), "xlabel": "predicted joint torque (N*m)",
                         "ylabel": "mean residual tau_j (N*m)"})
