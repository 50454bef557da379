"""Base configs: ``LeggedRobotCfg`` (environment) and ``LeggedRobotCfgPPO`` (rsl-rl-lib 5.x runner).

Robot and task configs subclass these and override a few values (see envs/biped_jump/config.py).
Units: s, m, rad, N*m, kg. Robot/actuator numbers live in the robot's parameter files
(resources/robots/<robot>/robot.toml, actuators.toml), not here.
"""

from __future__ import annotations

from legged_tendon.envs.base.config import BaseConfig


class LeggedRobotCfg(BaseConfig):
    class env:
        num_envs = 4096
        episode_length_s = 10.0          # s
        send_timeouts = True             # extras["time_outs"] for bootstrapping
        env_spacing = 2.0                # m, only for viewers / USD export

    class init_state:
        base_height = None               # m; None = standing height of the default pose
        joint_pos_noise = 0.05           # rad, uniform +- around the default pose at reset
        joint_vel_noise = 0.1            # rad/s
        base_height_noise = 0.0          # m
        base_lin_vel_noise = 0.1         # m/s
        base_ang_vel_noise = 0.1         # rad/s

    class control:
        control_type = "P"               # "P": motor-space PD targets; "T": motor torques
        action_scale = 0.4               # rad (P) per unit action; for T see torque_scale
        torque_scale = 20.0              # N*m per unit action (T)
        stiffness = {"hip_pitch": 300.0, "hip_roll": 300.0, "hip_yaw": 150.0, "knee_pitch": 300.0,
                     "ankle_pitch": 150.0}   # joint-space impedance realised by the motors, N*m/rad
        damping = {"hip_pitch": 6.0, "hip_roll": 6.0, "hip_yaw": 3.0, "knee_pitch": 6.0,
                   "ankle_pitch": 3.0}      # N*m*s/rad
        decimation = 4                   # physics substeps per policy step (integer)
        clip_actions = 5.0

    class asset:
        robot = "tendon_biped"           # folder under resources/robots
        foot_bodies = ("*left_foot", "*right_foot")
        terminate_base_height = 0.45     # m: base below this ends the episode
        terminate_tilt = 0.9             # rad: roll or pitch beyond this ends the episode
        max_joint_vel = 60.0             # rad/s: beyond this the state counts as exploding
        max_base_vel = 15.0              # m/s

    class actuator:
        file = None                      # actuator parameter file (None: the robot's actuators.toml); its
                                         # [[effects]] are simulated (a fitted file, or a "plant" file)
        model = "coupled"                # "coupled" (tendon chain) or "direct" (joint torques)
        clip_mode = None                 # None = robot's bound mode; "static" = peak torque only
        elastic = "residual"             # simulated tendon stretch: none | stretch | residual
        apply_motor_error = True         # apply the lambda attenuation in the simulator
        bound_mode = None                # override the robot file's bound mode (paper, power_conserving, dc_motor)

    class domain_rand:
        randomize_friction = True
        friction_range = (0.6, 1.25)
        randomize_base_mass = True
        added_mass_range = (-1.0, 2.0)   # kg on the torso
        push_robots = True
        push_interval_s = 4.0
        max_push_vel_xy = 0.4            # m/s
        randomize_motor_strength = True
        motor_strength_range = (0.9, 1.1)
        randomize_lambda = True          # uniform in the robot's lambda_range (tendon joints)
        randomize_stiffness = True
        stiffness_scale_range = (0.8, 1.2)  # K_true / K_nominal
        randomize_epsilon = False
        epsilon_range = (0.01, 0.1)      # rad/s
        action_delay_range = (0, 1)      # control steps, inclusive (the actuator's first stage)

    class rewards:
        class scales:
            termination = -0.0
            torques = -1.0e-5
            dof_pos_limits = -10.0
            torque_limits = -0.0
            action_rate = -0.0
        soft_dof_pos_limit = 0.9         # fraction of the joint range
        only_positive_rewards = False
        base_height_target = 0.8         # m

    class observations:
        policy = ("base_ang_vel", "projected_gravity", "dof_pos", "dof_vel", "actions")
        critic = ("base_lin_vel", "base_ang_vel", "projected_gravity", "dof_pos", "dof_vel", "actions",
                  "base_height", "foot_contact")
        clip = 100.0                     # every observation is clipped to +-clip (after scaling)
        add_noise = True                 # uniform noise on the policy group
        noise_level = 1.0                # multiplies every term's noise
        class scales:                    # term -> factor (the term's SI value times this; default 1)
            base_lin_vel = 2.0
            base_ang_vel = 0.25
            dof_vel = 0.05
            foot_force = 0.002
        class noise:                     # term -> half width of the uniform noise, in the term's SI units
            dof_pos = 0.01
            dof_vel = 1.5
            base_ang_vel = 0.2
            projected_gravity = 0.05

    class sim:
        physics_dt = 0.005               # physics substep, s (control period control_dt = physics_dt * decimation)
        solver = "mujoco"                # mujoco | featherstone | xpbd
        iterations = 10
        ls_iterations = 10
        njmax = 80
        nconmax = 40
        cone = "pyramidal"
        use_cuda_graph = True            # capture the physics substeps as a Warp graph (CUDA; CPU with MuJoCo)
        compile_post_physics = "auto"    # torch.compile the post-physics torch work into fused kernels:
                                         # True / False / "auto" (on CUDA devices)
        graph_post_physics = True        # also capture it as a torch CUDA graph (CUDA only; checked against
                                         # the uncaptured step by scripts/check_step.py)
        graph_warp_resets = True         # include the Warp resets (solver, FK, chain) in that graph
        deterministic = False            # run-to-run reproducible MuJoCo-Warp stepping on CUDA (slower; for
                                         # comparing two runs, e.g. scripts/check_step.py)


class LeggedRobotCfgPPO(BaseConfig):
    seed = 1

    class runner:
        num_steps_per_env = 24
        max_iterations = 1500
        save_interval = 100
        experiment_name = "legged_tendon"
        run_name = ""
        logger = "tensorboard"
        check_for_nan = True
        obs_groups = {"actor": ["policy"], "critic": ["critic"]}

    class algorithm:
        class_name = "PPO"
        num_learning_epochs = 5
        num_mini_batches = 4
        clip_param = 0.2
        gamma = 0.99
        lam = 0.95
        value_loss_coef = 1.0
        entropy_coef = 0.005
        learning_rate = 3.0e-4
        max_grad_norm = 1.0
        schedule = "adaptive"
        desired_kl = 0.01

    class actor:
        class_name = "MLPModel"
        hidden_dims = [256, 256, 128]
        activation = "relu"
        obs_normalization = True
        class distribution_cfg:
            class_name = "GaussianDistribution"
            init_std = 1.0

    class critic:
        class_name = "MLPModel"
        hidden_dims = [256, 256, 128]
        activation = "relu"
        obs_normalization = True


def runner_dict(train_cfg) -> dict:
    """rsl-rl-lib 5.x runner config (a fresh dict) from a resolved LeggedRobotCfgPPO."""
    d = train_cfg.to_dict()
    out = dict(d["runner"])
    out.pop("max_iterations")
    out.pop("experiment_name")
    out["algorithm"] = d["algorithm"]
    out["actor"] = d["actor"]
    out["critic"] = d["critic"]
    out["seed"] = d["seed"]
    return out
