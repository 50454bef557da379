"""The actuator chain inside the environment, for biped_jump (coupled, dynamic bound),
biped_jump_static (coupled, static clip) and biped_jump_direct (joint torques):

* in the loop: with one physics substep per control step (``control.decimation = 1``) the chain
  runs exactly once per ``env.step`` on the state just before it, so every chain buffer after the
  step must equal ``chain_ref.actuator_chain_ref`` on (q, qd, delayed clipped actions, tau_prev)
  captured before the step, with the env's randomised per-env parameters;
* stand-alone: ``env.chain.step`` on the env's current state with known actions equals the reference;
* Newton's ``control.joint_f`` carries ``tau_j`` on the joints and zero on the floating base;
* the chain is wired from the config (gains, action scale, default pose, clip mode, transmission).

Expected values come from the NumPy reference and from the parameter files, not from the env."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import warp as wp
from conftest import assert_close32

from legged_tendon import ROBOTS_DIR
from legged_tendon.assets.actuator_params import load_actuator_params
from legged_tendon.assets.robot_params import load_robot_params
from legged_tendon.envs.base.config import resolve
from legged_tendon.envs.registry import get_task, make_env
from legged_tendon.kernels.chain import BUFFERS
from legged_tendon.kernels.chain_ref import actuator_chain_ref
from legged_tendon.kernels.torque_bound_ref import BOUND_MODE_IDS

N, D, M = 4, 10, 5
TASKS = ("biped_jump", "biped_jump_static", "biped_jump_direct")
JOINTS = ("hip_pitch", "hip_roll", "hip_yaw", "knee_pitch", "ankle_pitch")  # per leg, MJCF order
PARAMS = load_actuator_params(ROBOTS_DIR / "tendon_biped" / "actuators.toml")
ROBOT = load_robot_params(ROBOTS_DIR / "tendon_biped" / "robot.toml")

@pytest.fixture(scope="module", params=TASKS)
def built_env(request):
    """One env per task for the module: 4 envs, one physics substep per control step, no pushes."""
    env, _ = make_env(request.param, {"env.num_envs": N, "control.decimation": 1, "domain_rand.push_robots": False},
                      device="cpu", seed=11)
    return request.param, env


@pytest.fixture
def task_env(built_env):
    """(task name, env) reset to a fresh start for each test."""
    built_env[1].reset()
    return built_env


def warm_up(env, steps: int = 8, seed: int = 0) -> None:
    """A few steps with moderate random actions (tau_prev, error terms and velocities non-zero)."""
    gen = torch.Generator().manual_seed(seed)
    for _ in range(steps):
        env.step(0.4 * (2 * torch.rand(N, D, generator=gen) - 1))


def compare(env, want: dict[str, np.ndarray], tag: str) -> None:
    got = {k: v.numpy().astype(np.float64) for k, v in env.act.items()}
    pos = float(np.abs(want["m_pos"]).max() + np.abs(want["m_target"]).max())
    scales = {"e1": pos, "e2": pos, "dtau_e": 1e6 * 0.015**2 * pos}  # float32 rounding of the angles
    for name in BUFFERS:
        assert_close32(got[name], want[name], scale=scales.get(name), rtol=1e-4, name=f"{tag}: {name}")
    assert_close32(env.act_penalty.numpy(), want["penalty"], rtol=1e-4, name=f"{tag}: penalty")


def joint_f(env) -> torch.Tensor:
    return wp.to_torch(env.worlds.control.joint_f).view(N, 6 + D)


# ---------------------------------------------------------------------------------------- in the loop
def test_in_loop_chain_equals_reference(task_env):
    name, env = task_env
    warm_up(env)
    q0 = env.dof_pos.numpy().astype(np.float64)
    qd0 = env.dof_vel.numpy().astype(np.float64)
    tau_prev0 = env.chain.tau_prev.numpy().astype(np.float64)
    prev_actions = env.actions.clone()
    delay = env.action_delay.clone()
    assert np.abs(tau_prev0).max() > 1.0 and np.abs(qd0).max() > 0.01
    gen = torch.Generator().manual_seed(99)
    a = 0.4 * (2 * torch.rand(N, D, generator=gen) - 1)
    a[0, 3] = 9.0  # clipped to control.clip_actions = 5
    _, _, dones, _ = env.step(a)
    assert not dones.any(), "an env reset during the step (its parameters were resampled)"
    clipped = a.clamp(-5.0, 5.0)
    applied = torch.where(delay[:, None] == 0, clipped, prev_actions).numpy().astype(np.float64)
    want = actuator_chain_ref(env.chain, q0, qd0, applied, tau_prev0)
    compare(env, want, f"{name} in loop")
    assert torch.equal(joint_f(env)[:, 6:], env.act["tau_j"])
    np.testing.assert_array_equal(env.chain.tau_prev.numpy(), env.act["tau_m"].numpy())


def test_standalone_chain_step_equals_reference(task_env):
    name, env = task_env
    warm_up(env, seed=1)
    chain = env.chain
    saved_tau_prev = chain.tau_prev.numpy().copy()
    rng = np.random.default_rng(7)
    actions = rng.uniform(-1.5, 1.5, size=(N, D)).astype(np.float32)
    tau_prev = rng.uniform(-40.0, 40.0, size=(N, D)).astype(np.float32)
    chain.tau_prev.assign(tau_prev)
    scratch = wp.zeros((N, D), dtype=float, device="cpu")
    q0 = env.dof_pos.numpy().astype(np.float64)
    qd0 = env.dof_vel.numpy().astype(np.float64)
    try:
        chain.step(env.dof_pos, env.dof_vel, wp.array(actions, dtype=float, device="cpu"), scratch)
        want = actuator_chain_ref(chain, q0, qd0, actions.astype(np.float64), tau_prev.astype(np.float64))
        compare(env, want, f"{name} stand-alone")
        np.testing.assert_array_equal(scratch.numpy(), env.act["tau_j"].numpy())
    finally:
        chain.tau_prev.assign(saved_tau_prev)


def test_joint_f_has_zero_base_and_tau_j_on_joints(task_env):
    _, env = task_env
    warm_up(env, steps=3, seed=2)
    jf = joint_f(env)
    assert not jf[:, :6].any()
    assert torch.equal(jf[:, 6:], env.act["tau_j"])
    assert env.act["tau_j"].abs().max() > 0.1


# ---------------------------------------------------------------------------------------- wiring
def test_chain_gains_scale_and_default_pose(task_env):
    name, env = task_env
    cfg = resolve(get_task(name).env_cfg)
    kp = [cfg.control.stiffness[j] for j in JOINTS] * 2
    kd = [cfg.control.damping[j] for j in JOINTS] * 2
    np.testing.assert_allclose(env.chain.kp.numpy(), kp, rtol=1e-7)
    np.testing.assert_allclose(env.chain.kd.numpy(), kd, rtol=1e-7)
    np.testing.assert_allclose(env.chain.action_scale.numpy(), [cfg.control.action_scale] * D, rtol=1e-7)
    # P targets are offsets from each leg's own default pose (the right leg mirrors roll/yaw)
    default = [ROBOT.default_angle(leg, j) for leg in ("left", "right") for j in JOINTS]
    np.testing.assert_allclose(env.chain.q_default.numpy(), default, atol=1e-7)
    assert env.chain.cfg.control_type == "P"


def test_clip_mode_and_transmission_per_task(task_env):
    name, env = task_env
    ch = env.chain
    A = ch.transmission.A_np  # (legs, M, M)
    assert A.shape == (2, M, M)
    assert ch.safe_mode == BOUND_MODE_IDS[PARAMS.bound_mode]
    if name == "biped_jump_direct":
        np.testing.assert_array_equal(A, np.stack([np.eye(M)] * 2))
        assert not ch.lam.numpy().any() and not ch.compliance.numpy().any() and ch.apply_err == 0
        assert ch.clip_mode == BOUND_MODE_IDS[PARAMS.bound_mode]
    else:
        np.testing.assert_allclose(A, np.stack([PARAMS.torque_map()] * 2), rtol=1e-12)
        assert ch.apply_err == 1
        want_clip = "static" if name == "biped_jump_static" else PARAMS.bound_mode
        assert ch.clip_mode == BOUND_MODE_IDS[want_clip]


def test_clip_bound_per_task(task_env):
    """static: the clip bound is the peak joint torque k * tau_pk regardless of speed; the dynamic
    tasks clip at the velocity-dependent safe bound (equal to tau_j_safe)."""
    name, env = task_env
    warm_up(env, steps=5, seed=3)
    b = env.act["b_j_clip"].numpy()
    safe = env.act["tau_j_safe"].numpy()
    if name == "biped_jump_static":
        np.testing.assert_allclose(b, np.tile(PARAMS.k * PARAMS.peak_torque, (N, 2)), rtol=1e-6)
    else:
        np.testing.assert_array_equal(b, safe)
        assert (safe <= np.tile(PARAMS.k * PARAMS.peak_torque, 2) + 1e-4).all()


def test_applied_torques_follow_clip_strength_attenuation_and_map(task_env):
    """tau_m = clip(tau_cmd, +-tau_m_bound) * strength * (1 - lambda) (coupled; no attenuation in the
    direct model) and tau_j = A tau_m per leg (A = I for the direct model)."""
    name, env = task_env
    warm_up(env, steps=3, seed=4)
    a = {k: v.numpy().astype(np.float64) for k, v in env.act.items()}
    att = np.ones((N, D)) if name == "biped_jump_direct" else 1.0 - env.chain_lam.numpy()
    want_m = np.clip(a["tau_cmd"], -a["tau_m_bound"], a["tau_m_bound"]) * env.chain_strength.numpy() * att
    np.testing.assert_allclose(a["tau_m"], want_m, rtol=1e-5, atol=1e-5)
    A = np.eye(M) if name == "biped_jump_direct" else PARAMS.torque_map()
    want_j = np.einsum("ij,nlj->nli", A, a["tau_m"].reshape(N, 2, M)).reshape(N, D)
    np.testing.assert_allclose(a["tau_j"], want_j, rtol=1e-5, atol=1e-4)
    if name == "biped_jump_direct":
        assert not a["dtau"].any()  # no error model
    else:
        assert np.abs(a["dtau"]).max() > 0
