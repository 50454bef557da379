"""The effect library: physical effects as composable pieces of the actuator chain, each with a NumPy
stage (the workbench) and a Warp stage (the simulator).

Built-in effects (name: stage, column kind):

=========================  ============  ======  ===========================================
name                       stage         column  parameters
=========================  ============  ======  ===========================================
delay                      command       motor   d (s)
motor_lag                  command       motor   T_m (s)
dead_zone                  motor         motor   delta (N*m)
current_saturation         motor         motor   rho (1)
torque_speed_saturation    motor         motor   g (s/rad)
cogging                    motor         motor   a_s, a_c (N*m), n (1/rev)
thermal_derating           motor         motor   alpha (1/(N*m)^2), T_th (s)
coupling_error             transmission  joint   dJ_0, dJ_1, dJ_2 (1)
asymmetric_efficiency      transmission  joint   mu_f, mu_b (1)
capstan_friction           transmission  joint   mu (1), tau_pre (N*m)
coulomb_viscous            joint         joint   F_c (N*m), b (N*m*s/rad), v_c (rad/s)
stribeck                   joint         joint   F_c, dF (N*m), v_s (rad/s), b (N*m*s/rad)
joint_spring               joint         joint   k_s (N*m/rad)
sensor_offset_scale        sensor        joint   scale (1), offset (N*m)
tendon_stiffness           encoder       motor   s (1)
tendon_slack               encoder       motor   s_len (m)
backlash                   encoder       motor   b (rad)
joint_encoder_scale        encoder       joint   s (1)
encoder_offset             encoder       motor   o (rad)
=========================  ============  ======  ===========================================

Register your own with :func:`register_effect` (see :mod:`legged_tendon.actuator.effects.registry`); an
effect file named in an actuator file's ``effect_modules`` or in ``$LEGGED_TENDON_EFFECTS`` is imported
automatically (:mod:`legged_tendon.actuator.effects.plugins`).
"""

from legged_tendon.actuator.effects.base import STAGES, Effect, EffectError, EffectInstance, Param
from legged_tendon.actuator.effects.command import DeadZone, Delay, MotorLag
from legged_tendon.actuator.effects.friction import CoulombViscous, JointSpring, Stribeck
from legged_tendon.actuator.effects.motor import Cogging, ThermalDerating
from legged_tendon.actuator.effects.plugins import load_effect_modules, load_from_env
from legged_tendon.actuator.effects.registry import effect_names, get_effect, register_effect, unregister_effect
from legged_tendon.actuator.effects.saturation import CurrentSaturation, TorqueSpeedSaturation
from legged_tendon.actuator.effects.sensor import EncoderOffset, JointEncoderScale, SensorOffsetScale
from legged_tendon.actuator.effects.tendon import Backlash, TendonSlack, TendonStiffness
from legged_tendon.actuator.effects.transmission import AsymmetricEfficiency, CapstanFriction, CouplingError

BUILTIN = (Delay, MotorLag, DeadZone, CurrentSaturation, TorqueSpeedSaturation, Cogging, ThermalDerating,
           CouplingError, AsymmetricEfficiency, CapstanFriction, CoulombViscous, Stribeck, JointSpring,
           SensorOffsetScale, TendonStiffness, TendonSlack, Backlash, JointEncoderScale, EncoderOffset)
for _cls in BUILTIN:
    if _cls.name not in effect_names():
        register_effect(_cls)
load_from_env()  # user effect files named in $LEGGED_TENDON_EFFECTS

__all__ = ["BUILTIN", "STAGES", "Effect", "EffectError", "EffectInstance", "Param", "effect_names",
           "get_effect", "load_effect_modules", "register_effect", "unregister_effect"]
