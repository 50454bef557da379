"""Guards and wiring of the env and the actuator chain that the mutation check (tools/mutation_check.py)
needs a test for and that no other test file pins down by hand:

* observations: a NaN becomes 0 and +-inf becomes +-clip in both groups, finite values beyond
  observations.clip are clipped, the other envs' rows are untouched;
* terminations: roll or pitch beyond asset.terminate_tilt of either sign, the base below
  asset.terminate_base_height, a bad state (non-finite q or qd, |joint velocity| > max_joint_vel of
  either sign, base speed > max_base_vel); time-outs at episode_length_s / dt rounded up; the
  bad-state counter counts bad states only (not falls, not time-outs);
* resets touch the masked envs only;
* non-finite actions: the env's action guard (0, counted per env-step) and the chain's own guards
  (actions given straight to ``WarpChain.step``, a non-finite applied motor torque, a non-finite
  joint torque from an effect: never in joint_f nor in the chain's torque memory).

Expected values are written from the config's numbers (asset.*, observations.clip = 100,
observations.scales.dof_vel = 0.05, episode_length_s = 0.51 s with dt = 0.02 s), not read from the
code under test."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import warp as wp

from legged_tendon import ROBOTS_DIR
from legged_tendon.actuator.effects import EffectInstance, get_effect
from legged_tendon.actuator.spec import ActuatorSpec, ChainUse
from legged_tendon.actuator.warp_chain import WarpChain
from legged_tendon.assets.actuator_params import load_actuator_params
from legged_tendon.envs.registry import make_env

N, D = 4, 10
EPISODE_S = 0.51
MAX_LEN = 26  # 0.51 s / 0.02 s = 25.5, rounded up
CLIP = 100.0  # observations.clip
PARAMS = load_actuator_params(ROBOTS_DIR / "tendon_biped" / "actuators.toml")
# column offsets (written out): policy = base_ang_vel 3, projected_gravity 3, dof_pos 10, dof_vel 10, ...;
# critic = base_lin_vel 3, base_ang_vel 3, projected_gravity 3, dof_pos 10, dof_vel 10, ...
POLICY_DOF_POS, POLICY_DOF_VEL = 6, 16
CRITIC_DOF_POS, CRITIC_DOF_VEL = 9, 19


@pytest.fixture(scope="module")
def env():
    e, _ = make_env("biped_jump", {"env.num_envs": N, "env.episode_length_s": EPISODE_S,
                                   "domain_rand.push_robots": False}, device="cpu", seed=7)
    return e


def quat(axis: str, angle: float) -> torch.Tensor:
    """xyzw quaternion of a rotation by ``angle`` about x or y."""
    s, c = math.sin(angle / 2), math.cos(angle / 2)
    return torch.tensor([s, 0.0, 0.0, c] if axis == "x" else [0.0, s, 0.0, c])


def standing(env) -> None:
    """Every env upright at the start height, at rest, default pose, mid-episode."""
    env.reset()
    env.joint_q[:, :7] = env.default_joint_q[:, :7]
    env.joint_q[:, 7:] = env.default_dof_pos
    env.joint_qd.zero_()
    env.episode_length_buf = torch.full((N,), 5, dtype=torch.long)


def terminations(env) -> None:
    env._update_state()
    env._check_termination()


# ---------------------------------------------------------------------------------------- observations
def test_observations_scrub_nan_and_clip_inf(env):
    env.reset()
    env._compute_observations()
    clean = {g: env.obs_buf[g].clone() for g in ("policy", "critic")}
    env.joint_qd[0, 6 + 0] = float("nan")  # dof_vel of env 0, column 0
    env.joint_q[1, 7 + 3] = float("inf")  # dof_pos of env 1, column 3
    env.joint_q[2, 7 + 4] = float("-inf")  # dof_pos of env 2, column 4
    env._compute_observations()
    p, c = env.obs_buf["policy"], env.obs_buf["critic"]
    for g in (p, c):
        assert bool(torch.isfinite(g).all())
    assert float(c[0, CRITIC_DOF_VEL]) == 0.0 and float(p[0, POLICY_DOF_VEL]) == 0.0
    assert float(c[1, CRITIC_DOF_POS + 3]) == CLIP and float(p[1, POLICY_DOF_POS + 3]) == CLIP
    assert float(c[2, CRITIC_DOF_POS + 4]) == -CLIP and float(p[2, POLICY_DOF_POS + 4]) == -CLIP
    for g in ("policy", "critic"):
        assert torch.equal(env.obs_buf[g][3], clean[g][3]), g  # env 3 untouched
        # the rest of the corrupted rows is unchanged too
        for row, col in ((0, CRITIC_DOF_VEL if g == "critic" else POLICY_DOF_VEL),
                         (1, (CRITIC_DOF_POS if g == "critic" else POLICY_DOF_POS) + 3),
                         (2, (CRITIC_DOF_POS if g == "critic" else POLICY_DOF_POS) + 4)):
            keep = torch.ones(env.obs_buf[g].shape[1], dtype=torch.bool)
            keep[col] = False
            assert torch.equal(env.obs_buf[g][row, keep], clean[g][row, keep]), (g, row)
    env.reset()


def test_observations_are_clipped(env):
    """dof_vel 1e4 rad/s times the scale 0.05 is 500, clipped to 100 (both signs, both groups)."""
    env.reset()
    env.joint_qd[3, 6 + 1] = 1.0e4
    env.joint_qd[3, 6 + 2] = -1.0e4
    env.joint_qd[2, 6 + 1] = 1000.0  # 50: inside the clip, kept (critic: no noise)
    env._compute_observations()
    p, c = env.obs_buf["policy"], env.obs_buf["critic"]
    assert float(c[3, CRITIC_DOF_VEL + 1]) == CLIP and float(c[3, CRITIC_DOF_VEL + 2]) == -CLIP
    assert float(p[3, POLICY_DOF_VEL + 1]) == CLIP and float(p[3, POLICY_DOF_VEL + 2]) == -CLIP
    assert float(c[2, CRITIC_DOF_VEL + 1]) == pytest.approx(50.0, rel=1e-6)
    assert float(c.abs().max()) <= CLIP and float(p.abs().max()) <= CLIP
    env.reset()


# ---------------------------------------------------------------------------------------- terminations
def test_falls_terminate_for_either_sign_of_tilt_and_a_low_base(env):
    """asset.terminate_tilt = 0.9 rad, asset.terminate_base_height = 0.45 m."""
    standing(env)
    env.joint_q[0, 3:7] = quat("y", -1.0)  # pitch -1.0 rad
    env.joint_q[1, 3:7] = quat("x", -1.0)  # roll -1.0 rad
    env.joint_q[2, 2] = 0.40  # base below 0.45 m, upright
    env.joint_q[3, 3:7] = quat("y", 0.85)  # pitch inside the limit
    env.joint_q[3, 2] = 0.50  # above 0.45 m
    terminations(env)
    assert env.terminated_buf.tolist() == [True, True, True, False]
    assert env.reset_buf.tolist() == [True, True, True, False]
    assert not env.bad_state_buf.any() and not env.time_out_buf.any()
    standing(env)
    env.joint_q[0, 3:7] = quat("y", 1.0)  # pitch +1.0 rad
    env.joint_q[1, 3:7] = quat("x", 1.0)  # roll +1.0 rad
    env.joint_q[2, 3:7] = quat("x", -0.85)  # roll inside the limit
    terminations(env)
    assert env.terminated_buf.tolist() == [True, True, False, False]
    env.reset()


def test_bad_states_terminate(env):
    """asset.max_joint_vel = 60 rad/s (|qd|, either sign), asset.max_base_vel = 15 m/s (norm), and any
    non-finite q or qd."""
    standing(env)
    env.joint_qd[0, 6 + 3] = -61.0
    env.joint_qd[1, 0:3] = torch.tensor([-10.0, -12.0, 0.0])  # 15.6 m/s
    env.joint_qd[2, 6 + 5] = 59.0  # inside
    env.joint_qd[2, 0:3] = torch.tensor([9.0, -11.0, 0.0])  # 14.2 m/s: inside
    env.joint_qd[3, 6 + 2] = float("nan")
    terminations(env)
    assert env.bad_state_buf.tolist() == [True, True, False, True]
    assert env.terminated_buf.tolist() == [True, True, False, True]
    standing(env)
    env.joint_q[1, 7 + 0] = float("inf")
    env.joint_qd[2, 4] = float("nan")  # base angular velocity
    env.joint_qd[3, 6 + 9] = 61.0
    terminations(env)
    assert env.bad_state_buf.tolist() == [False, True, True, True]
    env.reset()


def test_time_out_at_the_rounded_up_episode_length(env):
    """0.51 s / 0.02 s = 25.5 -> 26 steps; a time-out is not a termination and gets no termination
    penalty."""
    assert env.max_episode_length == MAX_LEN
    standing(env)
    env.episode_length_buf = torch.tensor([MAX_LEN - 1, MAX_LEN, MAX_LEN + 1, 0])
    terminations(env)
    assert env.time_out_buf.tolist() == [False, True, True, False]
    assert env.reset_buf.tolist() == [False, True, True, False]
    assert not env.terminated_buf.any()
    assert env._reward_termination().tolist() == [0.0, 0.0, 0.0, 0.0]
    env.reset()


def test_bad_state_counter_counts_bad_states_only(env):
    """A fall and a time-out end episodes without counting; a NaN state counts once."""
    env.reset()
    for _ in range(3):
        env.step(torch.zeros(N, D))
    count0 = float(env.bad_state_count)
    env.joint_q[1, 3:7] = quat("x", 1.2)  # falls
    env.joint_qd[2, 6 + 3] = float("nan")  # bad state
    env.episode_length_buf = torch.tensor([MAX_LEN - 1, 3, 3, 3])  # env 0 times out this step
    _, _, dones, extras = env.step(torch.zeros(N, D))
    assert dones.tolist() == [True, True, True, False]
    assert extras["time_outs"].tolist() == [True, False, False, False]
    assert env.bad_state_buf.tolist() == [False, False, True, False]
    assert float(env.bad_state_count) == count0 + 1
    assert float(extras["log"]["/sim/bad_state_resets"]) == count0 + 1
    env.reset()


# ---------------------------------------------------------------------------------------- resets
def test_reset_writes_the_masked_envs_only(env):
    env.reset()
    gen = torch.Generator().manual_seed(2)
    for _ in range(4):
        env.step(0.3 * (2 * torch.rand(N, D, generator=gen) - 1))
    # a state no reset writes (a reset that wrote every env would already have written it at the steps)
    env.joint_q[:, 2] = torch.tensor([0.70, 0.71, 0.72, 0.73])
    env.joint_q[:, 7:] += 0.02 * torch.arange(1, N + 1)[:, None]
    env.joint_qd.uniform_(-1.0, 1.0, generator=gen)
    before = {"q": env.joint_q.clone(), "qd": env.joint_qd.clone(), "actions": env.actions.clone(),
              "last_actions": env.last_actions.clone(), "len": env.episode_length_buf.clone(),
              "tau_prev": torch.from_numpy(env.chain.tau_prev.numpy().copy())}
    assert bool((before["len"] == 4).all()) and float(before["actions"].abs().min()) > 0
    mask = torch.tensor([False, True, False, False])
    env._reset_envs(mask)
    keep = ~mask
    for name, now in (("q", env.joint_q), ("qd", env.joint_qd), ("actions", env.actions),
                      ("last_actions", env.last_actions), ("len", env.episode_length_buf),
                      ("tau_prev", torch.from_numpy(env.chain.tau_prev.numpy()))):
        assert torch.equal(now[keep], before[name][keep]), name
    assert int(env.episode_length_buf[1]) == 0
    assert not env.actions[1].any() and not env.last_actions[1].any()
    assert not env.chain.tau_prev.numpy()[1].any()
    np.testing.assert_array_equal(env.joint_q[1, 3:7].numpy(), [0.0, 0.0, 0.0, 1.0])
    assert float((env.joint_q[1, 7:] - env.default_dof_pos).abs().max()) <= env.cfg.init_state.joint_pos_noise + 1e-6
    env.reset()


# ---------------------------------------------------------------------------------------- non-finite actions
def test_env_replaces_nonfinite_actions_by_zero_and_counts_env_steps(env):
    """control.clip_actions = 5: a finite 7 becomes 5; NaN / +-inf become 0 (not +-5); the counter adds
    one per env-step that had a non-finite entry."""
    env.reset()
    count0 = float(env.nonfinite_action_steps)
    a = torch.full((N, D), 0.1)
    a[0, 4] = 7.0
    a[1, 3] = float("nan")
    a[2, 0], a[2, 5] = float("inf"), float("-inf")
    env.step(a)
    assert float(env.actions[0, 4]) == 5.0
    assert float(env.actions[1, 3]) == 0.0 and float(env.actions[2, 0]) == 0.0 and float(env.actions[2, 5]) == 0.0
    assert bool(torch.isfinite(env.actions).all())
    assert float(env.nonfinite_action_steps) == count0 + 2
    env.step(torch.zeros(N, D))
    assert float(env.nonfinite_action_steps) == count0 + 2
    env.reset()


def chain_of(n: int, effects=None, **use) -> WarpChain:
    spec = ActuatorSpec.build(PARAMS, ChainUse(**use))
    if effects is not None:
        spec = spec.with_effects(effects)
    return WarpChain(spec, n, "cpu")


def run(chain: WarpChain, q, qd, actions) -> dict[str, np.ndarray]:
    chain.tau_prev.zero_()
    jf = wp.zeros((chain.num_envs, D), dtype=float, device="cpu")
    arr = lambda x: wp.array(np.asarray(x, dtype=np.float32), dtype=float, device="cpu")
    chain.step(arr(q), arr(qd), arr(actions), jf)
    out = {k: v.numpy().astype(np.float64) for k, v in chain.buffers.items()}
    out["joint_f"] = jf.numpy().astype(np.float64)
    out["tau_prev"] = chain.tau_prev.numpy().astype(np.float64)
    return out


@pytest.mark.parametrize("control_type", ["P", "T"])
def test_chain_step_treats_nonfinite_actions_as_zero(control_type):
    """Actions given straight to WarpChain.step (no action stage): a non-finite entry acts as 0."""
    wp.init()
    chain = chain_of(3, control_type=control_type, action_scale=(0.4,) * 5 if control_type == "P" else (20.0,) * 5)
    rng = np.random.default_rng(1)
    q = rng.uniform(-0.3, 0.3, (3, D))
    qd = rng.uniform(-1.0, 1.0, (3, D))
    a = rng.uniform(-1.0, 1.0, (3, D))
    a[0, 3], a[1, 0], a[1, 9] = np.nan, np.inf, -np.inf
    zero = a.copy()
    zero[~np.isfinite(zero)] = 0.0
    got, want = run(chain, q, qd, a), run(chain, q, qd, zero)
    for name in ("q_target", "tau_cmd", "u", "tau_m", "tau_j", "joint_f", "tau_prev"):
        assert np.isfinite(got[name]).all(), name
        np.testing.assert_array_equal(got[name], want[name], err_msg=name)
    assert np.abs(want["tau_j"]).max() > 1.0


def test_nonfinite_applied_motor_torque_is_zeroed():
    """A non-finite motor strength (a per-env array the owner may overwrite) gives a non-finite motor
    torque: it is applied as 0, never reaches joint_f nor the chain's torque memory."""
    wp.init()
    chain = chain_of(2, control_type="T", action_scale=(20.0,) * 5)
    s = np.ones((2, D), dtype=np.float32)
    s[0, 3] = np.nan  # knee motor of the left leg, env 0
    chain.strength.assign(s)
    q = np.zeros((2, D))
    a = np.full((2, D), 0.5)
    got = run(chain, q, q, a)
    assert got["tau_m"][0, 3] == 0.0 and got["tau_prev"][0, 3] == 0.0 and got["tau_m_meas"][0, 3] == 0.0
    for name in ("tau_m", "tau_m_meas", "tau_j", "joint_f", "tau_prev"):
        assert np.isfinite(got[name]).all(), name
    np.testing.assert_array_equal(got["tau_m"][0, [0, 1, 2, 4]], got["tau_m"][1, [0, 1, 2, 4]])
    assert np.abs(got["tau_m"][1, 3]) > 1.0  # env 1 applies its knee torque


def test_nonfinite_joint_torque_never_reaches_the_simulator():
    """A joint effect with a non-finite parameter (joint_spring on column 0, env 0) makes tau_j
    non-finite there: joint_f, tau_j and the sensor reading are 0 instead; env 1 keeps its spring."""
    wp.init()
    spring = EffectInstance(get_effect("joint_spring"), 0, np.array([5.0]))
    chain = chain_of(2, [spring], control_type="T", action_scale=(20.0,) * 5)
    theta = chain.theta.numpy()
    theta[0, 0, 0] = np.nan
    chain.theta.assign(theta)
    q = np.full((2, D), 0.1)
    a = np.full((2, D), 0.3)
    got = run(chain, q, np.zeros((2, D)), a)
    for name in ("tau_j", "joint_f", "tau_j_meas"):
        assert np.isfinite(got[name]).all(), name
        assert got[name][0, 0] == 0.0, name
    np.testing.assert_array_equal(got["joint_f"][0, 1:], got["joint_f"][1, 1:])
    assert got["joint_f"][1, 0] != 0.0
