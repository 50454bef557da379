"""Sensor effects (stage "sensor", joint columns): joint-torque sensor offset and scale."""

from __future__ import annotations

import warp as wp

from legged_tendon.actuator.effects.base import Effect, Param
from legged_tendon.actuator.effects.context import ChainCtx


@wp.func
def sensor_offset_scale_wp(c: ChainCtx, env: int, leg: int, col: int, slot: int):
    c.tau_j_meas[env, col] = (1.0 + c.theta[env, slot, 0]) * c.tau_j_meas[env, col] + c.theta[env, slot, 1]


class SensorOffsetScale(Effect):
    """Offset and scale error of the joint-torque sensor: y = (1 + s) tau_j + o."""

    name = "sensor_offset_scale"
    title = "sensor offset / scale"
    stages = ("sensor",)
    index = "joint"
    params = (Param("scale", "1", -0.5, 0.5, 0.0, ((-0.12, -0.05), (0.05, 0.12)), doc="relative scale error"),
              Param("offset", "N*m", -20.0, 20.0, 0.0, ((-2.0, -0.5), (0.5, 2.0)), doc="offset"))
    channels = ("tau_j",)
    description = "The joint-torque sensor reads y = (1 + scale) tau_j + offset (the physics is unchanged)."
    excitation = "holding the joint at zero and at known loads"
    warp = {"sensor": sensor_offset_scale_wp}

    def apply(self, stage, sig, theta, joint, inputs):
        x = sig.tau_j_meas[:, :, joint]
        sig.tau_j_meas[:, :, joint] = (1.0 + theta[:, 0][:, None]) * x + theta[:, 1][:, None]


@wp.func
def joint_encoder_scale_wp(c: ChainCtx, env: int, leg: int, col: int, slot: int):
    c.q_meas[env, col] = (1.0 + c.theta[env, slot, 0]) * c.q[env, col]


class JointEncoderScale(Effect):
    """Scale error of a joint encoder: it reads (1 + s) q. The motor encoders then disagree with it by
    -s A^T q, which only a scale of the joint reading explains (a coupling error also changes the torques)."""

    name = "joint_encoder_scale"
    title = "joint-encoder scale error"
    stages = ("encoder",)
    index = "joint"
    params = (Param("s", "1", -0.2, 0.2, 0.0, ((-0.05, -0.015), (0.015, 0.05)), doc="relative scale error"),)
    channels = ("enc_err",)
    description = ("The joint encoder (or its calibration) reads q_meas = (1 + s) q. Against the logged q_meas the "
                   "motor encoders (right) show an error enc += -s/(1 + s) (A^T e_j) q_meas on every motor coupled to "
                   "the joint; the simulator's controller reads q_meas in its error model.")
    excitation = "large joint excursions at low load (the motor encoders are the reference)"
    warp = {"encoder": joint_encoder_scale_wp}

    def apply(self, stage, sig, theta, joint, inputs):
        leg, r = inputs.leg_of(joint)
        base = leg * inputs.M
        f = (theta[:, 0] / (1.0 + theta[:, 0]))[:, None]
        for m in range(inputs.M):
            a = inputs.A[r, m]
            if a != 0.0:
                sig.enc[:, :, base + m] -= f * a * inputs.q[None, :, joint]


@wp.func
def encoder_offset_wp(c: ChainCtx, env: int, leg: int, col: int, slot: int):
    c.enc[env, col] = c.enc[env, col] + c.theta[env, slot, 0]


class EncoderOffset(Effect):
    """Zero offset of a motor encoder against the joint encoders (an uncalibrated or lost home position)."""

    name = "encoder_offset"
    title = "motor-encoder zero offset"
    stages = ("encoder",)
    index = "motor"
    params = (Param("o", "rad", -3.2, 3.2, 0.0, ((-0.2, -0.02), (0.02, 0.2)), doc="zero offset, motor side"),)
    channels = ("enc_err",)
    description = ("The motor encoder of motor i reads theta_m + o: enc += o (motor side, constant). The simulated "
                   "controller reads the offset reading too, as a robot whose encoder zero was never calibrated.")
    excitation = "any: the offset shows in every sample (calibrate the zero against the joint encoders)"
    warp = {"encoder": encoder_offset_wp}

    def apply(self, stage, sig, theta, joint, inputs):
        sig.enc[:, :, joint] += theta[:, 0][:, None]
