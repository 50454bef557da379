"""biped_jump and its baselines as short diffs of the base configs.

biped_jump          tendon coupling + error model + dynamic (velocity-dependent) bound  (paper's method)
biped_jump_static   same chain, actions clipped by the static peak torque instead       (paper Sec. 3.2)
biped_jump_direct   direct joint torques, no coupling/error model, dynamic bound        (paper Sec. 3.1)
"""

from __future__ import annotations

from legged_tendon.envs.base.legged_robot_config import LeggedRobotCfg, LeggedRobotCfgPPO


class BipedJumpCfg(LeggedRobotCfg):
    extra_sections = ("jump",)

    class jump:
        period = 0.9              # s, one jump cycle
        stance_fraction = 0.6     # share of the cycle meant for ground contact
        crouch_depth = 0.05       # m below standing height at mid-stance
        apex_gain = 0.22          # m above standing height at mid-flight (target)
        height_sigma = 0.10       # m, width of the height-tracking kernel
        impact_force = 280.0      # N per foot (about m*g) above which landing force is penalised

    class rewards(LeggedRobotCfg.rewards):
        class scales(LeggedRobotCfg.rewards.scales):
            # the paper's terms (Sec. 2.4.3)
            base_height = -20.0
            torques = -1.0e-5
            dof_pos_limits = -10.0
            feet_stance = -2.0
            feet_swing = -2.0
            torque_limits = -0.01
            # what clean jumps need on top
            height_tracking = 6.0
            alive = 1.0
            jump_height = 10.0
            orientation = -5.0
            ang_vel_xy = -0.05
            lin_vel_xy = -1.0
            action_rate = -0.01
            dof_acc = -2.0e-7
            hip_deviation = -1.0
            feet_symmetry = -0.5
            landing_impact = -0.002
            termination = -200.0

    class observations(LeggedRobotCfg.observations):
        policy = ("base_ang_vel", "projected_gravity", "dof_pos", "dof_vel", "actions", "phase")
        critic = ("base_lin_vel", "base_ang_vel", "projected_gravity", "dof_pos", "dof_vel", "actions", "phase",
                  "base_height", "height_target", "foot_contact", "foot_force", "torque_headroom",
                  "actuator_params")


class BipedJumpCfgPPO(LeggedRobotCfgPPO):
    class runner(LeggedRobotCfgPPO.runner):
        experiment_name = "biped_jump"
        max_iterations = 3000     # paper Sec. 2.4.3
        save_interval = 50

    class actor(LeggedRobotCfgPPO.actor):
        class distribution_cfg(LeggedRobotCfgPPO.actor.distribution_cfg):
            init_std = 0.5


class BipedJumpStaticCfg(BipedJumpCfg):
    class actuator(BipedJumpCfg.actuator):
        clip_mode = "static"


class BipedJumpStaticCfgPPO(BipedJumpCfgPPO):
    class runner(BipedJumpCfgPPO.runner):
        experiment_name = "biped_jump_static"


class BipedJumpDirectCfg(BipedJumpCfg):
    class actuator(BipedJumpCfg.actuator):
        model = "direct"
        elastic = "none"
        apply_motor_error = False

    class domain_rand(BipedJumpCfg.domain_rand):
        randomize_lambda = False
        randomize_stiffness = False


class BipedJumpDirectCfgPPO(BipedJumpCfgPPO):
    class runner(BipedJumpCfgPPO.runner):
        experiment_name = "biped_jump_direct"
