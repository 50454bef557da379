"""The biped_jump environment on the CPU with 4 envs: observation groups and their layout (SI terms
times ``observations.scales.<term>``, noise ``observations.noise.<term>`` on the policy group), step
outputs, finiteness under random actions, episode extras, time-outs, resets of selected envs only,
recovery from a NaN state, action clipping/delay (in the chain), the per-env randomisation ranges and
the residual encoder stretch they cause.

One environment is built for the module (Newton world construction costs seconds); every test
starts from ``env.reset()`` so the tests do not depend on their order. The episode is shortened to
0.51 s (26 control steps of 0.02 s) so time-outs happen within a few steps."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import warp as wp

from legged_tendon import ROBOTS_DIR
from legged_tendon.assets.actuator_params import load_actuator_params
from legged_tendon.assets.robot_params import load_robot_params
from legged_tendon.envs.base.config import resolve
from legged_tendon.envs.registry import get_task, make_env

N = 4
D = 10
EPISODE_S = 0.51
MAX_LEN = 26  # 0.51 s / (0.005 s * 4 substeps) = 25.5 -> the 26th step reaches 0.52 s >= 0.51 s
# width of every observation term (written out here, not taken from the env)
TERM_DIMS = {"base_lin_vel": 3, "base_ang_vel": 3, "projected_gravity": 3, "dof_pos": D, "dof_vel": D,
             "actions": D, "phase": 2, "base_height": 1, "height_target": 1, "foot_contact": 2, "foot_force": 2,
             "torque_headroom": D, "actuator_params": 3}
PARAMS = load_actuator_params(ROBOTS_DIR / "tendon_biped" / "actuators.toml")
ROBOT = load_robot_params(ROBOTS_DIR / "tendon_biped" / "robot.toml")
# default pose, left leg then right (MJCF order), from robot.toml
DEFAULT_Q = np.array([ROBOT.default_angle(leg, j) for leg in ("left", "right")
                      for j in ("hip_pitch", "hip_roll", "hip_yaw", "knee_pitch", "ankle_pitch")])


@pytest.fixture(scope="module")
def env():
    e, _ = make_env("biped_jump", {"env.num_envs": N, "env.episode_length_s": EPISODE_S,
                                   "domain_rand.push_robots": False}, device="cpu", seed=3)
    return e


@pytest.fixture(scope="module")
def cfg():
    return resolve(get_task("biped_jump").env_cfg)


def zeros() -> torch.Tensor:
    return torch.zeros(N, D)


def scale(cfg, term: str) -> float:
    """observations.scales.<term>, default 1 (the term's SI value times this)."""
    return float(cfg.observations.scales.get(term, 1.0))


def delay_of(env) -> torch.Tensor:
    """The chain's per-env action delay (control steps)."""
    return wp.to_torch(env.chain.action_delay)


def offsets(terms) -> dict[str, slice]:
    out, i = {}, 0
    for t in terms:
        out[t] = slice(i, i + TERM_DIMS[t])
        i += TERM_DIMS[t]
    return out


def rotate_inverse_np(quat_xyzw: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R(q)^T v for unit quaternions (N, 4) xyzw, via the rotation matrix."""
    x, y, z, w = quat_xyzw.T
    R = np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], 1)
    return np.einsum("nji,nj->ni", R, v)


# ---------------------------------------------------------------------------------------- observations
def test_observation_groups_and_widths(env, cfg):
    obs, _ = env.reset()
    assert set(obs.keys()) == {"policy", "critic"}
    policy_w = sum(TERM_DIMS[t] for t in cfg.observations.policy)
    critic_w = sum(TERM_DIMS[t] for t in cfg.observations.critic)
    assert (policy_w, critic_w) == (38, 60)
    assert tuple(obs["policy"].shape) == (N, policy_w)
    assert tuple(obs["critic"].shape) == (N, critic_w)
    assert obs["policy"].dtype == torch.float32
    again = env.get_observations()
    assert again is not obs and torch.equal(again["policy"], obs["policy"]) and torch.equal(again["critic"], obs["critic"])


def test_critic_observation_layout(env, cfg):
    env.reset()
    gen = torch.Generator().manual_seed(1)
    for _ in range(3):
        obs, *_ = env.step(0.3 * (2 * torch.rand(N, D, generator=gen) - 1))
    c = obs["critic"].numpy()
    sl = offsets(cfg.observations.critic)
    sc = lambda term: scale(cfg, term)
    # the scales of the config (SI term times scale; terms without an entry: 1)
    assert (sc("base_lin_vel"), sc("base_ang_vel"), sc("dof_vel"), sc("foot_force")) == (2.0, 0.25, 0.05, 0.002)
    assert sc("dof_pos") == sc("base_height") == sc("actions") == 1.0
    q = env.joint_q.numpy().astype(np.float64)
    qd = env.joint_qd.numpy().astype(np.float64)
    np.testing.assert_allclose(c[:, sl["base_height"]][:, 0], q[:, 2] * sc("base_height"), atol=1e-6)
    np.testing.assert_allclose(c[:, sl["dof_pos"]], (q[:, 7:] - DEFAULT_Q) * sc("dof_pos"), atol=1e-5)
    np.testing.assert_allclose(c[:, sl["dof_vel"]], qd[:, 6:] * sc("dof_vel"), atol=1e-5)
    np.testing.assert_allclose(c[:, sl["actions"]], env.actions.numpy(), atol=0)
    grav = rotate_inverse_np(q[:, 3:7], np.tile([0.0, 0.0, -1.0], (N, 1)))
    np.testing.assert_allclose(c[:, sl["projected_gravity"]], grav, atol=1e-5)
    ang = rotate_inverse_np(q[:, 3:7], qd[:, 3:6])
    np.testing.assert_allclose(c[:, sl["base_ang_vel"]], ang * sc("base_ang_vel"), atol=1e-5)
    lin = rotate_inverse_np(q[:, 3:7], qd[:, 0:3])
    np.testing.assert_allclose(c[:, sl["base_lin_vel"]], lin * sc("base_lin_vel"), atol=1e-5)
    force = env.foot_force.numpy()
    np.testing.assert_array_equal(c[:, sl["foot_contact"]], (force > 1.0).astype(np.float32))
    np.testing.assert_allclose(c[:, sl["foot_force"]], force * sc("foot_force"), atol=1e-6)
    a = {k: v.numpy().astype(np.float64) for k, v in env.act.items()}
    np.testing.assert_allclose(c[:, sl["torque_headroom"]], a["tau_j"] / (a["tau_j_safe"] + 1.0), rtol=1e-5, atol=1e-6)
    tendon = [3, 4]  # knee, ankle of the first leg
    K = env.chain_K.numpy().astype(np.float64)
    want = np.concatenate([env.chain_lam.numpy()[:, tendon] * 10.0, (K / PARAMS.K)[:, None] - 1.0], axis=1)
    np.testing.assert_allclose(c[:, sl["actuator_params"]], want, rtol=1e-5, atol=1e-6)
    phi = (env.episode_length_buf.numpy() * 0.02 / cfg.jump.period) % 1.0
    np.testing.assert_allclose(c[:, sl["phase"]], np.stack([np.sin(2 * np.pi * phi), np.cos(2 * np.pi * phi)], 1),
                               atol=1e-5)


def test_policy_observation_noise(env, cfg):
    env.reset()
    obs, *_ = env.step(zeros())
    p, c = obs["policy"].numpy(), obs["critic"].numpy()
    ps, cs = offsets(cfg.observations.policy), offsets(cfg.observations.critic)
    noise = cfg.observations.noise
    assert dict(noise.items()) == {"dof_pos": 0.01, "dof_vel": 1.5, "base_ang_vel": 0.2, "projected_gravity": 0.05}
    assert cfg.observations.add_noise and cfg.observations.noise_level == 1.0
    # half width in SI units * noise_level (1) * the term's scale, uniform +-
    bounds = {term: noise[term] * scale(cfg, term) for term in ("dof_pos", "dof_vel", "base_ang_vel", "projected_gravity")}
    for term, b in bounds.items():
        diff = p[:, ps[term]] - c[:, cs[term]]
        assert np.abs(diff).max() <= b * (1 + 1e-5), term
        assert np.abs(diff).max() > 0.05 * b, f"{term}: no noise added"
    np.testing.assert_array_equal(p[:, ps["actions"]], c[:, cs["actions"]])  # no noise on actions
    np.testing.assert_array_equal(p[:, ps["phase"]], c[:, cs["phase"]])


def test_observation_scale_and_noise_overrides_are_applied_by_term_name():
    """observations.scales.<term> / observations.noise.<term> of a term not in the defaults act on that
    term only; noise_level multiplies every half width; add_noise = False switches noise off."""
    e, _ = make_env("biped_jump", {"env.num_envs": N, "domain_rand.push_robots": False,
                                   "observations.scales.phase": 3.0, "observations.noise.phase": 0.1,
                                   "observations.noise_level": 2.0}, device="cpu", seed=4)
    e.reset()
    cfg = e.cfg
    obs, *_ = e.step(zeros())
    p, c = obs["policy"].numpy(), obs["critic"].numpy()
    ps, cs = offsets(cfg.observations.policy), offsets(cfg.observations.critic)
    phi = (e.episode_length_buf.numpy() * 0.02 / cfg.jump.period) % 1.0
    clean = np.stack([np.sin(2 * np.pi * phi), np.cos(2 * np.pi * phi)], 1)
    np.testing.assert_allclose(c[:, cs["phase"]], 3.0 * clean, atol=1e-5)  # scaled, no noise on the critic
    diff = p[:, ps["phase"]] - c[:, cs["phase"]]
    assert np.abs(diff).max() <= 0.1 * 2.0 * 3.0 * (1 + 1e-5) and np.abs(diff).max() > 0.05 * 0.6
    diff = p[:, ps["dof_vel"]] - c[:, cs["dof_vel"]]  # the default dof_vel noise, doubled by noise_level
    assert np.abs(diff).max() <= 1.5 * 2.0 * 0.05 * (1 + 1e-5) and np.abs(diff).max() > 1.5 * 0.05
    quiet, _ = make_env("biped_jump", {"env.num_envs": N, "domain_rand.push_robots": False,
                                       "observations.add_noise": False}, device="cpu", seed=4)
    obs, *_ = quiet.step(zeros())
    ps, cs = offsets(quiet.cfg.observations.policy), offsets(quiet.cfg.observations.critic)
    for term in quiet.cfg.observations.policy:
        np.testing.assert_array_equal(obs["policy"][:, ps[term]].numpy(), obs["critic"][:, cs[term]].numpy(), term)


# ---------------------------------------------------------------------------------------- step
def test_random_actions_stay_finite(env, cfg):
    env.reset()
    gen = torch.Generator().manual_seed(0)
    clip = cfg.observations.clip
    any_done = False
    for _ in range(100):
        obs, rew, dones, extras = env.step(2 * torch.rand(N, D, generator=gen) - 1)
        assert rew.shape == (N,) and rew.dtype == torch.float32
        assert dones.shape == (N,) and dones.dtype == torch.bool
        assert extras["time_outs"].shape == (N,) and extras["time_outs"].dtype == torch.bool
        assert torch.isfinite(rew).all()
        assert torch.isfinite(env.joint_q).all() and torch.isfinite(env.joint_qd).all()
        for name in ("tau_j", "tau_j_safe", "tau_m", "tau_cmd"):
            assert torch.isfinite(env.act[name]).all(), name
        for g in ("policy", "critic"):
            assert torch.isfinite(obs[g]).all() and obs[g].abs().max() <= clip
        any_done |= bool(dones.any())
    assert any_done  # 100 steps > 26-step episodes: at least the time-outs
    assert (env.episode_length_buf < MAX_LEN).all()


def test_episode_extras_cover_every_nonzero_reward(env, cfg):
    env.reset()
    for _ in range(MAX_LEN):
        _, _, _, extras = env.step(zeros())
    nonzero = {f"rew_{k}" for k, v in cfg.rewards.scales.items() if v != 0.0}
    assert set(extras["episode"]) == nonzero
    for k, v in extras["episode"].items():
        assert v.numel() == 1 and torch.isfinite(v), k
    assert extras["episode"]["rew_alive"] > 0  # a full episode of +1 * dt per step was logged
    assert "/sim/bad_state_resets" in extras["log"]
    assert "/actuator/nonfinite_action_steps" in extras["log"]


def test_alive_episode_sum(env, cfg):
    """rew_alive = mean over envs of the finished episode's sum of scale * dt, per episode second."""
    env.reset()
    for _ in range(MAX_LEN):
        _, _, dones, extras = env.step(zeros())
    assert dones.all()
    expected = cfg.rewards.scales.alive * 0.02 * MAX_LEN / EPISODE_S
    assert float(extras["episode"]["rew_alive"]) == pytest.approx(expected, rel=1e-5)


def test_time_out_after_max_episode_length(env):
    assert env.max_episode_length == MAX_LEN
    env.reset()
    for i in range(MAX_LEN - 1):
        _, _, dones, extras = env.step(zeros())
        assert not dones.any(), f"step {i + 1}: unexpected episode end"
        assert not extras["time_outs"].any()
    assert (env.episode_length_buf == MAX_LEN - 1).all()
    _, _, dones, extras = env.step(zeros())
    assert dones.all() and extras["time_outs"].all()
    assert not env.terminated_buf.any()
    assert (env.episode_length_buf == 0).all()


# ---------------------------------------------------------------------------------------- resets
def test_reset_of_selected_env_only(env, cfg):
    env.reset()
    for _ in range(5):
        env.step(zeros())
    before_len = env.episode_length_buf.clone()
    # tip env 1 over by 1.2 rad of roll (beyond asset.terminate_tilt = 0.9) with the feet off the ground
    env.joint_q[1, 3:7] = torch.tensor([math.sin(0.6), 0.0, 0.0, math.cos(0.6)])
    obs, _, dones, extras = env.step(zeros())
    assert dones.tolist() == [False, True, False, False]
    assert env.terminated_buf.tolist() == [False, True, False, False]
    assert not extras["time_outs"].any()
    assert env.episode_length_buf.tolist() == [int(before_len[0]) + 1, 0, int(before_len[2]) + 1,
                                               int(before_len[3]) + 1]
    # env 1 is back at the (noisy) default state
    q, qd = env.joint_q[1].numpy(), env.joint_qd[1].numpy()
    init = cfg.init_state
    np.testing.assert_array_equal(q[:3], env.default_joint_q[1, :3].numpy())
    np.testing.assert_array_equal(q[3:7], [0.0, 0.0, 0.0, 1.0])
    assert np.abs(q[7:] - DEFAULT_Q).max() <= init.joint_pos_noise + 1e-6
    assert np.abs(qd[:3]).max() <= init.base_lin_vel_noise + 1e-6
    assert np.abs(qd[3:6]).max() <= init.base_ang_vel_noise + 1e-6
    assert np.abs(qd[6:]).max() <= init.joint_vel_noise + 1e-6
    assert not env.actions[1].any() and not env.chain.action_hist.numpy()[1].any()
    tau_prev = env.chain.tau_prev.numpy()
    assert not tau_prev[1].any() and np.abs(tau_prev[[0, 2, 3]]).min(1).max() > 0
    # the observation shows the reset state
    h = offsets(cfg.observations.critic)["base_height"]
    assert float(obs["critic"][1, h]) == pytest.approx(float(env.default_joint_q[1, 2]), abs=1e-6)
    # the others are still standing where they were
    assert (env.base_pos[[0, 2, 3], 2] > 0.7).all()


@pytest.mark.parametrize("buffer, index", [("joint_qd", 6 + 3), ("joint_q", 2)])
def test_nan_state_is_reset_and_counted(env, cfg, buffer, index):
    env.reset()
    for _ in range(3):
        env.step(zeros())
    count0 = float(env.bad_state_count)
    getattr(env, buffer)[2, index] = float("nan")
    obs, rew, dones, extras = env.step(zeros())
    assert dones.tolist() == [False, False, True, False]
    assert env.bad_state_buf.tolist() == [False, False, True, False]
    assert float(extras["log"]["/sim/bad_state_resets"]) == count0 + 1
    assert torch.isfinite(env.joint_q).all() and torch.isfinite(env.joint_qd).all()
    assert torch.isfinite(rew).all()
    for g in ("policy", "critic"):
        assert torch.isfinite(obs[g]).all()
    h = offsets(cfg.observations.critic)["base_height"]
    assert float(obs["critic"][2, h]) == pytest.approx(float(env.default_joint_q[2, 2]), abs=1e-6)
    assert np.isfinite(env.chain.tau_prev.numpy()).all()
    # the next steps run normally again
    for _ in range(3):
        obs, rew, dones, _ = env.step(zeros())
        assert not dones.any()
        assert torch.isfinite(env.act["tau_j"]).all() and torch.isfinite(rew).all()
    assert float(env.bad_state_count) == count0 + 1


# ---------------------------------------------------------------------------------------- actions
def test_action_clip_and_delay(env, cfg):
    env.reset()
    clip = cfg.control.clip_actions
    a1 = torch.full((N, D), 0.2)
    a1[:, 4] = 7.0  # beyond clip_actions = 5
    a2 = torch.full((N, D), -0.1)
    delay = delay_of(env).clone()
    assert set(delay.tolist()) <= {0, 1}
    applied = wp.to_torch(env.chain.delayed_actions)  # what the chain received this step
    env.step(a1)
    a1c = a1.clamp(-clip, clip)
    for e in range(N):
        want = a1c[e] if delay[e] == 0 else torch.zeros(D)
        assert torch.equal(applied[e], want), f"env {e} (delay {int(delay[e])})"
    assert torch.equal(env.actions, a1c)
    delay = delay_of(env).clone()
    env.step(a2)
    for e in range(N):
        want = a2[e] if delay[e] == 0 else a1c[e]
        assert torch.equal(applied[e], want), f"env {e} (delay {int(delay[e])})"
    assert torch.equal(env.last_actions, a1c)


def test_delay_covers_both_values_over_resets(env):
    seen = set()
    for _ in range(10):
        env.reset()
        seen |= set(delay_of(env).tolist())
    assert seen == {0, 1}


# ---------------------------------------------------------------------------------------- randomisation
def test_randomised_parameters_in_range(env, cfg):
    env.reset()
    dr = cfg.domain_rand
    p = PARAMS
    lam = env.chain_lam.numpy()
    tendon = np.tile(p.tendon_stage > 0, 2)
    lo, hi = p.lambda_range
    assert ((lam[:, tendon] >= lo - 1e-7) & (lam[:, tendon] <= hi + 1e-7)).all()
    assert np.unique(lam[:, tendon]).size > 1
    np.testing.assert_allclose(lam[:, ~tendon], np.tile(np.tile(p.lam, 2)[~tendon], (N, 1)), atol=1e-7)
    s = env.chain.strength.numpy()
    assert (s >= dr.motor_strength_range[0] - 1e-7).all() and (s <= dr.motor_strength_range[1] + 1e-7).all()
    assert np.unique(s).size > 1
    K = env.chain_K.numpy() / p.K
    assert (K >= dr.stiffness_scale_range[0] - 1e-6).all() and (K <= dr.stiffness_scale_range[1] + 1e-6).all()
    assert np.unique(K).size == N
    np.testing.assert_allclose(env.chain.eps.numpy(), p.epsilon, rtol=1e-6)  # randomize_epsilon is off
    fr = env.dr.friction.numpy()
    assert (fr >= dr.friction_range[0]).all() and (fr <= dr.friction_range[1]).all() and np.unique(fr).size == N
    m = env.dr.added_mass.numpy()
    assert (m >= dr.added_mass_range[0]).all() and (m <= dr.added_mass_range[1]).all() and np.unique(m).size == N


def test_residual_encoder_stretch_follows_randomised_stiffness(env):
    """residual elastic mode: the simulated encoders see enc = c * tau_prev with compliance
    c = 1/(K r^2) - 1/(K_nominal r^2) on tendon joints (K the env's randomised stiffness), 0 elsewhere;
    the motor angle is m_pos = A^T q + enc."""
    env.reset()
    p = PARAMS
    tendon = np.tile(p.tendon_stage > 0, 2)
    r2 = np.where(tendon, np.tile(p.r_m**2, 2), 1.0)  # r_m is 0 on direct-drive joints
    Kabs = env.chain_K.numpy().astype(np.float64)
    comp = np.where(tendon, 1.0 / (Kabs[:, None] * r2) - 1.0 / (p.K * r2), 0.0)
    assert np.abs(comp[:, tendon]).min() > 0  # every env's K differs from the nominal
    rng = np.random.default_rng(3)
    tau_prev = rng.uniform(-40.0, 40.0, (N, D)).astype(np.float32)
    chain = env.chain
    saved = chain.tau_prev.numpy().copy()
    scratch = wp.zeros((N, D), dtype=float, device="cpu")
    chain.tau_prev.assign(tau_prev)
    try:
        chain.step(env.dof_pos, env.dof_vel, wp.zeros((N, D), dtype=float, device="cpu"), scratch)
        enc = env.act["enc"].numpy().astype(np.float64)
        m_pos = env.act["m_pos"].numpy().astype(np.float64)
    finally:
        chain.tau_prev.assign(saved)
    want = comp * tau_prev
    np.testing.assert_allclose(enc, want, rtol=1e-4, atol=1e-7)
    q = env.dof_pos.numpy().astype(np.float64).reshape(N, 2, 5)
    rigid = np.einsum("ji,nlj->nli", p.torque_map(), q).reshape(N, D)
    np.testing.assert_allclose(m_pos, rigid + want, rtol=1e-5, atol=1e-5)


def test_joint_f_carries_tau_j(env):
    env.reset()
    gen = torch.Generator().manual_seed(5)
    env.step(0.5 * (2 * torch.rand(N, D, generator=gen) - 1))
    jf = wp.to_torch(env.worlds.control.joint_f).view(N, 6 + D)
    assert not jf[:, :6].any()
    assert torch.equal(jf[:, 6:], env.act["tau_j"])
    assert env.act["tau_j"].abs().max() > 0


def test_returned_observations_are_not_overwritten_by_the_next_step(env):
    """rsl_rl's PPO keeps the observation TensorDict of step t while stepping to t+1: the env must
    hand out copies, not its in-place buffers."""
    import torch

    env.reset()
    obs0 = env.get_observations()
    snap0 = obs0["policy"].clone()
    obs1, rew1, done1, _ = env.step(0.5 * torch.ones(env.num_envs, env.num_actions))
    snap1, rew_snap = obs1["critic"].clone(), rew1.clone()
    env.step(-0.5 * torch.ones(env.num_envs, env.num_actions))
    assert torch.equal(obs0["policy"], snap0)
    assert torch.equal(obs1["critic"], snap1)
    assert torch.equal(rew1, rew_snap)
    assert not torch.equal(env.obs_buf["critic"], snap1)


def test_assigning_episode_length_buf_writes_in_place(env):
    """rsl_rl's learn(init_at_random_ep_len=True) assigns env.episode_length_buf; the env must keep
    its buffer object (a captured graph holds it) and take the values."""
    import torch

    env.reset()
    buf = env.episode_length_buf
    env.episode_length_buf = torch.full_like(buf, 7)
    assert env.episode_length_buf is buf and int(buf[0]) == 7
    env.step(torch.zeros(env.num_envs, env.num_actions))
    assert int(env.episode_length_buf[0]) == 8
