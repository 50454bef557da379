"""Every reward term of biped_jump on a tiny hand-made state, with values and signs worked out by hand
(issue 13): the terms (``_reward_<name>``), the total reward (sum of ``scale * dt * term``, added to
``rew_buf``), the per-episode sums and ``extras["episode"]``, the soft-limit penalty from the actuator
chain into the reward, and the NaN scrub of the terms.

One env of 4 worlds is built for the module. ``hand_state`` writes the Newton state (base pose and
velocities, joint positions and velocities, foot forces and foot heights), the previous actions and
joint velocities, the chain's torque buffers and the episode flags directly, then lets the env derive
its state buffers (``_update_state``: base-frame velocities, projected gravity, contacts, foot
positions). The expected values (``HAND``) are numbers written below from that state, not calls of
the terms.

The state, per env (stand = the standing height the worlds start at; phase = t / 0.9 s mod 1,
stance while phase < 0.6; dt = 0.005 s * 4 substeps = 0.02 s):

    env 0  t = 0     stance, height target = stand        base at stand - 0.10, left foot down only,
           foot forces (300, 0) N, foot heights (0.05, 0.15) m, tau_j = 10 (col 0), -20 (col 3),
           world base velocity (0.5, -1.5, 2.0) m/s, terminated (not a time-out)
    env 1  t = 0     stance, target = stand               base at stand + 0.05 (above standing, in
           stance), both feet down (200, 250 N), actions (0.75 at col 2, -1 at col 7) after (0.25, 0),
           joint velocity 1.0 rad/s at col 4 after 0.5, chain penalty (1.5, 2.5) N*m per leg,
           terminated and timed out
    env 2  t = 0.60  flight, target = stand + 0.22 sin(pi (2/3 - 0.6) / 0.4) = stand + 0.11
           base at stand + 0.21, pitched by asin(0.6) (projected gravity (0.6, 0, -0.8)), both feet
           in the air, left hip pitch 0.58 rad and left knee 0.065 rad (soft limits, 90 % of the
           ranges [-1.8, 0.6] and [0, 2.3]: [-1.68, 0.48] and [0.115, 2.185]), timed out
    env 3  t = 0.72  flight, target = stand + 0.22 sin(pi (0.8 - 0.6) / 0.4) = stand + 0.22
           base at stand + 0.30 (above the 0.22 m cap), right foot down (400 N), foot heights
           (0.25, 0.05), base angular velocity (1, -2, 3) rad/s, left hip roll +0.1 rad and right
           hip yaw -0.2 rad off the default pose
"""

from __future__ import annotations

import math

import pytest
import torch
import warp as wp

from legged_tendon import ROBOTS_DIR
from legged_tendon.assets.robot_params import load_robot_params
from legged_tendon.envs.base.rewards import BaseRewards
from legged_tendon.envs.registry import make_env

N, D = 4, 10
DT = 0.02  # s: sim.physics_dt 0.005 * control.decimation 4
EPISODE_S = 10.0  # env.episode_length_s (default)
ROBOT = load_robot_params(ROBOTS_DIR / "tendon_biped" / "robot.toml")
DEFAULT_Q = [ROBOT.default_angle(leg, j) for leg in ("left", "right")
             for j in ("hip_pitch", "hip_roll", "hip_yaw", "knee_pitch", "ankle_pitch")]
E = math.exp

# rewards.scales of biped_jump (envs/biped_jump/config.py), written out
SCALES = {"base_height": -20.0, "torques": -1.0e-5, "dof_pos_limits": -10.0, "feet_stance": -2.0, "feet_swing": -2.0,
          "torque_limits": -0.01, "height_tracking": 6.0, "alive": 1.0, "jump_height": 10.0, "orientation": -5.0,
          "ang_vel_xy": -0.05, "lin_vel_xy": -1.0, "action_rate": -0.01, "dof_acc": -2.0e-7, "hip_deviation": -1.0,
          "feet_symmetry": -0.5, "landing_impact": -0.002, "termination": -200.0}

# the value of every term in the state above, env 0..3, by hand
HAND = {
    "termination": [1.0, 0.0, 0.0, 0.0],           # terminated and not a time-out: env 0 only
    "alive": [1.0, 1.0, 1.0, 1.0],
    "torques": [10.0**2 + 20.0**2, 0.0, 0.0, 0.0],   # sum tau_j^2
    "dof_pos_limits": [0.0, 0.0, (0.58 - 0.48) + (0.115 - 0.065), 0.0],
    "torque_limits": [0.0, 1.5 + 2.5, 0.0, 0.0],     # the chain's penalty, summed over the legs
    "action_rate": [0.0, (0.75 - 0.25) ** 2 + (-1.0 - 0.0) ** 2, 0.0, 0.0],
    "dof_vel": [0.0, 1.0**2, 0.0, 0.0],              # (not in the task's scales)
    "dof_acc": [0.0, ((1.0 - 0.5) / DT) ** 2, 0.0, 0.0],
    "orientation": [0.0, 0.0, 0.6**2, 0.0],
    "ang_vel_xy": [0.0, 0.0, 0.0, 1.0**2 + 2.0**2],
    "lin_vel_xy": [0.5**2 + 1.5**2, 0.0, 0.0, 0.0],
    "base_height": [0.10**2, 0.05**2, (0.21 - 0.11) ** 2, (0.30 - 0.22) ** 2],
    "height_tracking": [E(-(0.10**2) / 0.1**2), E(-(0.05**2) / 0.1**2), E(-(0.10**2) / 0.1**2),
                        E(-(0.08**2) / 0.1**2)],
    "jump_height": [0.0, 0.0, 0.21, 0.22],           # flight only, capped at apex_gain 0.22 m
    "feet_stance": [1.0, 0.0, 0.0, 0.0],             # feet in the air during stance
    "feet_swing": [0.0, 0.0, 0.0, 1.0],              # feet on the ground during flight
    "feet_symmetry": [1.0 + 100.0 * 0.10**2, 0.0, 0.0, 1.0 + 100.0 * 0.20**2],
    "hip_deviation": [0.0, 0.0, 0.0, 0.1 + 0.2],
    "landing_impact": [300.0 - 280.0, 0.0, 0.0, 400.0 - 280.0],
}


@pytest.fixture(scope="module")
def env():
    e, _ = make_env("biped_jump", {"env.num_envs": N, "domain_rand.push_robots": False}, device="cpu", seed=5)
    return e


def t(values) -> torch.Tensor:
    return torch.tensor(values, dtype=torch.float32)


def hand_state(env) -> None:
    """Write the module docstring's state into the env (every buffer a reward term reads)."""
    env.reset()
    stand = env.base_init_height
    q, qd = env.joint_q, env.joint_qd
    q[:, 0:2] = 0.0
    q[:, 2] = t([stand - 0.10, stand + 0.05, stand + 0.21, stand + 0.30])
    q[:, 3:7] = t([0.0, 0.0, 0.0, 1.0])
    th = math.asin(0.6)
    q[2, 3:7] = t([0.0, math.sin(th / 2), 0.0, math.cos(th / 2)])  # pitch about y
    q[:, 7:] = t(DEFAULT_Q)
    q[2, 7 + 0], q[2, 7 + 3] = 0.58, 0.065  # left hip pitch, left knee
    q[3, 7 + 1] += 0.1  # left hip roll
    q[3, 7 + 7] -= 0.2  # right hip yaw
    qd.zero_()
    qd[0, 0:3] = t([0.5, -1.5, 2.0])
    qd[3, 3:6] = t([1.0, -2.0, 3.0])
    qd[1, 6 + 4] = 1.0
    env.last_dof_vel.zero_()
    env.last_dof_vel[1, 4] = 0.5
    env.actions.zero_()
    env.last_actions.zero_()
    env.actions[1, 2], env.last_actions[1, 2] = 0.75, 0.25
    env.actions[1, 7] = -1.0
    env.foot_force.copy_(t([[300.0, 0.0], [200.0, 250.0], [0.0, 0.0], [0.0, 400.0]]))
    feet_z = t([[0.05, 0.15], [0.05, 0.05], [0.30, 0.30], [0.25, 0.05]])
    for k, body in enumerate(env.foot_body_ids):
        env.body_q[:, body, 2] = feet_z[:, k]
    env._update_state()
    for name in ("tau_j", "tau_cmd"):
        env.act[name].zero_()
    env.act["tau_j"][0, 0], env.act["tau_j"][0, 3] = 10.0, -20.0
    env.act_penalty.zero_()
    env.act_penalty[1] = t([1.5, 2.5])
    env.episode_length_buf = torch.tensor([0, 0, 30, 36])
    env.terminated_buf.copy_(torch.tensor([True, True, False, False]))
    env.time_out_buf.copy_(torch.tensor([False, True, True, False]))
    env.reset_buf.copy_(env.terminated_buf | env.time_out_buf)
    env.bad_state_buf.zero_()


def hand_total() -> torch.Tensor:
    """sum over the task's terms of scale * dt * value, per env."""
    return sum(SCALES[k] * DT * t(HAND[k]) for k in SCALES)


def close(got: torch.Tensor, want, name: str = "") -> None:
    torch.testing.assert_close(got.float(), t(want) if not torch.is_tensor(want) else want.float(), rtol=1e-5,
                               atol=1e-6, msg=lambda m: f"{name}: {m}")


def clear_episode_bookkeeping(env) -> None:
    for d in (env.episode_sums, env.last_episode_sums, env.extras["episode"]):
        for v in d.values():
            v.zero_()
    env.finished_once.zero_()


# ---------------------------------------------------------------------------------------- set-up
def test_scales_and_state_are_the_hand_worked_ones(env):
    """The config's scales are the ones written here, every term has a hand case, the env multiplies
    the scales by dt = 0.02 s, and the state derives what the docstring says."""
    assert {k: v for k, v in env.cfg.rewards.scales.items() if v != 0.0} == SCALES
    assert set(HAND) == set(env.reward_terms())
    assert env.dt == pytest.approx(DT)
    assert env.reward_scales == pytest.approx({k: v * DT for k, v in SCALES.items()})
    assert ROBOT.joint_range("left", "hip_pitch") == pytest.approx((-1.8, 0.6))
    assert ROBOT.joint_range("left", "knee_pitch") == pytest.approx((0.0, 2.3))
    hand_state(env)
    assert env.stance_mask.tolist() == [True, True, False, False]
    stand = env.base_init_height
    close(env.height_target, [stand, stand, stand + 0.11, stand + 0.22], "height_target")
    close(env.projected_gravity[2], [0.6, 0.0, -0.8], "projected gravity (env 2)")
    assert env.foot_contact.tolist() == [[True, False], [True, True], [False, False], [False, True]]


# ---------------------------------------------------------------------------------------- every term
@pytest.mark.parametrize("name", sorted(HAND))
def test_term_by_hand(env, name):
    hand_state(env)
    close(getattr(env, f"_reward_{name}")(), HAND[name], name)


def test_base_class_base_height_uses_the_fixed_target(env):
    """LeggedRobot's base_height (overridden by BipedJump) is (h - rewards.base_height_target)^2, 0.8 m."""
    hand_state(env)
    stand = env.base_init_height
    want = [(stand + dz - 0.8) ** 2 for dz in (-0.10, 0.05, 0.21, 0.30)]
    close(BaseRewards._reward_base_height(env), want, "base_height (base class)")


# ---------------------------------------------------------------------------------------- audit cases
def test_jump_height_counts_only_in_flight(env):
    """env 1 is 0.05 m above standing in stance: no jump reward; env 2 in flight gets its 0.21 m."""
    hand_state(env)
    r = env._reward_jump_height()
    assert float(r[1]) == 0.0
    assert float(r[2]) == pytest.approx(0.21, abs=1e-5)
    env.episode_length_buf = torch.tensor([30, 30, 0, 0])  # swap the phases: env 1 now flies, env 2 stands
    r = env._reward_jump_height()
    assert float(r[1]) == pytest.approx(0.05, abs=1e-5) and float(r[2]) == 0.0


def test_feet_stance_penalises_feet_off_the_ground_in_stance(env):
    """Stance: a foot in the air counts (env 0: 1), both feet down do not (env 1: 0); flight: 0."""
    hand_state(env)
    r = env._reward_feet_stance()
    assert r.tolist() == [1.0, 0.0, 0.0, 0.0]
    contrib = env.reward_scales["feet_stance"] * r
    assert float(contrib[0]) == pytest.approx(-2.0 * DT) and float(contrib[1]) == 0.0


def test_torque_limits_is_a_penalty(env):
    """A chain penalty (commands beyond 0.95 of the bound) lowers the total reward by 0.01 * dt * penalty."""
    hand_state(env)
    env._compute_reward()
    with_pen = env.rew_buf.clone()
    env.act_penalty.zero_()
    env._compute_reward()
    without = env.rew_buf.clone()
    close(with_pen - without, [0.0, -0.01 * DT * 4.0, 0.0, 0.0], "total with - without penalty")
    assert float(with_pen[1]) < float(without[1])


def test_commands_over_the_soft_bound_reach_the_reward_as_a_penalty(env):
    """The chain's penalty, sum_j max(|tau_cmd_j| - 0.95 tau_m,bound_j, 0) (paper eq. 31), is the
    torque_limits term: zero for a small command, positive for P targets 2 rad off (action 5 * 0.4 rad),
    and it lowers the total reward."""
    env.reset()
    actions = torch.zeros(N, D)
    actions[1:] = 5.0
    saved = env.chain.tau_prev.numpy().copy()
    scratch = wp.zeros((N, D), dtype=float, device="cpu")
    env.joint_qd.zero_()  # at rest with no torque memory: the bound is the same for both signs of the command
    env.chain.tau_prev.zero_()
    try:
        env.chain.step(env.dof_pos, env.dof_vel, actions, scratch)
    finally:
        env.chain.tau_prev.assign(saved)
    cmd, hi = env.act["tau_cmd"].double(), env.act["tau_m_bound"].double()
    lo = env.act["tau_m_bound_lo"].double() if "tau_m_bound_lo" in env.act else -hi
    torch.testing.assert_close(lo, -hi)  # paper bound mode at rest: symmetric, [-b, b]
    want = (cmd.abs() - 0.95 * hi).clamp(min=0.0).sum(1)
    assert float(want[0]) == 0.0 and bool((want[1:] > 10.0).all()), want
    got = env._reward_torque_limits()
    torch.testing.assert_close(got.double(), want, rtol=1e-5, atol=1e-4)
    env._compute_reward()
    with_pen = env.rew_buf.clone()
    env.act_penalty.zero_()
    env._compute_reward()
    drop = (with_pen - env.rew_buf).double()
    torch.testing.assert_close(drop, -0.01 * DT * want, rtol=1e-4, atol=1e-6)
    assert bool((drop[1:] < 0).all())


# ---------------------------------------------------------------------------------------- total, episode sums
def test_total_reward_is_the_sum_of_scaled_terms(env):
    """rew_buf = sum_k scale_k * dt * term_k, added (not subtracted), no clamp at 0 (only_positive_rewards
    is off): env 0 ends by falling (-200 * 0.02) and its total is about -4.07."""
    hand_state(env)
    assert env.cfg.rewards.only_positive_rewards is False
    env._compute_reward()
    want = hand_total()
    close(env.rew_buf, want, "rew_buf")
    assert float(env.rew_buf[0]) < -4.0
    assert float(env.rew_buf[3]) > 0.0  # alive + tracking + jump height outweigh env 3's penalties
    # one term by itself: its sign is the scale's
    for name in ("alive", "jump_height", "height_tracking"):
        assert float((env.reward_scales[name] * getattr(env, f"_reward_{name}")()).min()) >= 0.0
    assert float(env.reward_scales["termination"] * env._reward_termination()[0]) == pytest.approx(-200.0 * DT)


def test_episode_sums_and_extras(env):
    """episode_sums accumulate scale * dt * term per env; at an env's reset its sum becomes the last
    episode's and is cleared; extras["episode"]["rew_<k>"] is the mean over the envs that finished an
    episode of that last sum, per episode second (episode_length_s = 10 s)."""
    hand_state(env)
    clear_episode_bookkeeping(env)
    per_step = {k: SCALES[k] * DT * t(HAND[k]) for k in SCALES}
    env._compute_reward()
    env._compute_reward()
    for k in SCALES:
        close(env.episode_sums[k], 2 * per_step[k], f"episode_sums[{k}] after 2 steps")
    # envs 0 and 2 finish their episodes
    env.reset_buf.copy_(torch.tensor([True, False, True, False]))
    env._reset_done()
    for k in SCALES:
        close(env.extras["episode"][f"rew_{k}"].reshape(1),
              ((2 * per_step[k][0] + 2 * per_step[k][2]) / 2 / EPISODE_S).reshape(1), f"extras rew_{k}")
        close(env.episode_sums[k], t([0.0, 2.0, 0.0, 2.0]) * per_step[k], f"episode_sums[{k}] after the reset")
    assert float(env.extras["episode"]["rew_alive"]) == pytest.approx(2 * DT / EPISODE_S, rel=1e-5)
    # one more step (same state), then env 1 finishes its 3-step episode: mean over envs 0, 1, 2
    hand_state(env)
    env._compute_reward()
    env.reset_buf.copy_(torch.tensor([False, True, False, False]))
    env._reset_done()
    for k in SCALES:
        want = (2 * per_step[k][0] + 3 * per_step[k][1] + 2 * per_step[k][2]) / 3 / EPISODE_S
        close(env.extras["episode"][f"rew_{k}"].reshape(1), want.reshape(1), f"extras rew_{k} (3 finished)")
        close(env.episode_sums[k], t([1.0, 0.0, 1.0, 3.0]) * per_step[k], f"episode_sums[{k}] (env 1 reset)")
    clear_episode_bookkeeping(env)


def test_non_finite_terms_are_scrubbed(env):
    """A NaN / inf term value counts as 0 in rew_buf and the episode sums; the other envs keep theirs."""
    hand_state(env)
    clear_episode_bookkeeping(env)
    env.act["tau_j"][2, 0] = float("nan")  # torques term of env 2: NaN
    env.act["tau_j"][3, 1] = float("inf")  # env 3: inf
    env._compute_reward()
    want = hand_total()
    torq = SCALES["torques"] * DT * t(HAND["torques"])
    want[2] -= torq[2]
    want[3] -= torq[3]
    close(env.rew_buf, want, "rew_buf with non-finite torques")
    for k in SCALES:
        assert bool(torch.isfinite(env.episode_sums[k]).all()), k
    assert float(env.episode_sums["torques"][2]) == 0.0 and float(env.episode_sums["torques"][3]) == 0.0
    clear_episode_bookkeeping(env)
