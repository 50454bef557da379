"""The actuator chain inside the environment, for biped_jump (coupled, dynamic bound),
biped_jump_static (coupled, static clip), biped_jump_direct (joint torques) and biped_jump with
changed actuator settings (an "inscribed" box mapping, a bound-mode override, another ankle pulley):

* in the loop: with one physics substep per control step (``control.decimation = 1``) the chain
  runs exactly once per ``env.step`` on the state just before it, so every chain buffer after the
  step must equal ``numpy_chain.chain_step`` on (q, qd, delayed clipped actions, tau_prev) captured
  before the step, with the env's randomised per-env parameters;
* stand-alone: ``env.chain.step`` on chosen states equals the reference;
* Newton's ``control.joint_f`` carries ``tau_j`` on the joints and zero on the floating base;
* the chain is wired from the config and the actuator file (gains, action scale, default pose, clip
  mode, bound mode, box mapping, pulley radii, the file's effects);
* non-finite actions become 0 before the chain and are counted.

The reference's ``ActuatorSpec`` is built HERE from the parameter file and the task config's values
(never the env's own spec). Expected values come from that NumPy reference and from the parameter
files, not from the env."""

from __future__ import annotations

import collections
import re
from pathlib import Path

import numpy as np
import pytest
import torch
import warp as wp
from conftest import assert_close32

from legged_tendon import ROBOTS_DIR
from legged_tendon.actuator.numpy_chain import chain_step
from legged_tendon.actuator.spec import ActuatorSpec, ChainUse
from legged_tendon.assets.actuator_params import load_actuator_params
from legged_tendon.assets.robot_params import load_robot_params
from legged_tendon.envs.base.config import resolve
from legged_tendon.envs.registry import get_task, make_env

N, D, M = 4, 10, 5
TASKS = ("biped_jump", "biped_jump_static", "biped_jump_direct")
LEGS = ("left", "right")
JOINTS = ("hip_pitch", "hip_roll", "hip_yaw", "knee_pitch", "ankle_pitch")  # per leg, MJCF order
JOINT_NAMES = tuple(f"{leg}_{j}" for leg in LEGS for j in JOINTS)
KNEE, ANKLE = [3, 8], [4, 9]  # columns of both legs
ROBOT_DIR = ROBOTS_DIR / "tendon_biped"
ACTUATORS = ROBOT_DIR / "actuators.toml"
PLANT = ROBOT_DIR / "plant_hidden_effects.toml"
PARAMS = load_actuator_params(ACTUATORS)
ROBOT = load_robot_params(ROBOT_DIR / "robot.toml")
BASE = {"env.num_envs": N, "control.decimation": 1, "domain_rand.push_robots": False}
SEED = 11
ANKLE_R_M = 0.011  # m, the ankle motor pulley of the changed file (actuators.toml: 0.015)
# width of the policy group's terms of biped_jump, in order (written out here, not taken from the env)
POLICY = (("base_ang_vel", 3), ("projected_gravity", 3), ("dof_pos", D), ("dof_vel", D), ("actions", D), ("phase", 2))
# buffers the chain fills (at least these; the reference's keys, minus the per-leg penalty)
BUFFER_NAMES = {"q_target", "tau_pd", "m_pos", "m_vel", "m_target", "enc", "e1", "e2", "dtau_e", "dtau", "tau_cmd", "u",
                "tau_j_safe", "tau_j_safe_lo", "b_j_clip", "b_j_clip_lo", "tau_m_bound", "tau_m_bound_lo", "tau_m", "tau_j",
                "tau_j_meas"}

# variant -> (task, extra env overrides, actuator file key or None = actuators.toml)
VARIANTS = {
    "biped_jump": ("biped_jump", {}, None),
    "biped_jump_static": ("biped_jump_static", {}, None),
    "biped_jump_direct": ("biped_jump_direct", {}, None),
    "inscribed": ("biped_jump", {}, "inscribed"),
    "power_conserving": ("biped_jump", {"actuator.bound_mode": "power_conserving"}, None),
    "dc_motor": ("biped_jump", {"actuator.bound_mode": "dc_motor"}, None),
    "ankle_r_m": ("biped_jump", {}, "ankle_r_m"),
    "plant": ("biped_jump", {}, "plant"),
    "twin": ("biped_jump", {}, None),  # a second nominal biped_jump (control of the plant comparison)
}


# ---------------------------------------------------------------------------------------- files, spec
def _edit(text: str, pattern: str, repl: str) -> str:
    new, n = re.subn(pattern, repl, text, flags=re.MULTILINE)
    assert n == 1, f"pattern {pattern!r} matched {n} times in actuators.toml"
    return new


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    """Copies of actuators.toml with one value changed, and the plant file."""
    folder = tmp_path_factory.mktemp("actuator_files")
    text = ACTUATORS.read_text()
    inscribed = folder / "actuators_inscribed.toml"
    inscribed.write_text(_edit(text, r'^box_mapping = \{ value = "abs"', 'box_mapping = { value = "inscribed"'))
    ankle = folder / "actuators_ankle_r_m.toml"
    ankle.write_text(_edit(text, r"^r_m = \{ value = \[0\.0, 0\.0, 0\.0, 0\.015, 0\.015\]",
                           f"r_m = {{ value = [0.0, 0.0, 0.0, 0.015, {ANKLE_R_M}]"))
    out = {"inscribed": inscribed, "ankle_r_m": ankle, "plant": PLANT}
    assert load_actuator_params(inscribed).box_mapping == "inscribed"
    np.testing.assert_array_equal(load_actuator_params(ankle).r_m, [0.0, 0.0, 0.0, 0.015, ANKLE_R_M])
    return out


def file_of(variant: str, files: dict[str, Path]) -> Path:
    key = VARIANTS[variant][2]
    return ACTUATORS if key is None else files[key]


def build_spec(task: str, file: Path = ACTUATORS, overrides: dict | None = None, **use_changes) -> ActuatorSpec:
    """The nominal chain (no effects) a task config describes, built from the parameter file and the
    config's values: the test's own spec for the NumPy reference."""
    cfg = resolve(get_task(task).env_cfg, overrides or {})
    params = load_actuator_params(file)
    if cfg.actuator.bound_mode is not None:
        params = params.replace(bound_mode=cfg.actuator.bound_mode)
    c, a = cfg.control, cfg.actuator
    scale = c.action_scale if c.control_type == "P" else c.torque_scale
    use = {"model": a.model, "control_type": c.control_type, "clip_mode": a.clip_mode, "elastic": a.elastic,
           "apply_motor_error": bool(a.apply_motor_error), "action_scale": (float(scale),) * M,
           "kp": tuple(float(c.stiffness[j]) for j in JOINTS), "kd": tuple(float(c.damping[j]) for j in JOINTS),
           "default_q": tuple(ROBOT.default_angle(leg, j) for leg in LEGS for j in JOINTS)}
    use.update(use_changes)
    return ActuatorSpec.build(params, ChainUse(**use), num_legs=2, joint_names=JOINT_NAMES, effects=())


def variant_spec(variant: str, files: dict[str, Path], **use_changes) -> ActuatorSpec:
    task, overrides, _ = VARIANTS[variant]
    return build_spec(task, file_of(variant, files), overrides, **use_changes)


# ---------------------------------------------------------------------------------------- envs
@pytest.fixture(scope="module")
def envs(files):
    """Lazily built envs, one per variant for the whole module: 4 envs, one physics substep per control
    step, no pushes, the same seed."""
    cache: dict[str, object] = {}

    def get(variant: str):
        if variant not in cache:
            task, overrides, key = VARIANTS[variant]
            ov = {**BASE, **overrides}
            if key is not None:
                ov["actuator.file"] = str(files[key]) if key != "plant" else "plant_hidden_effects.toml"
            cache[variant], _ = make_env(task, ov, device="cpu", seed=SEED)
        env = cache[variant]
        env.reset()
        return env

    return get


LOOP_VARIANTS = ("biped_jump", "biped_jump_static", "biped_jump_direct", "inscribed", "power_conserving", "dc_motor",
                 "ankle_r_m")


@pytest.fixture(params=LOOP_VARIANTS)
def variant_env(request, envs):
    """(variant, env) reset to a fresh start."""
    return request.param, envs(request.param)


@pytest.fixture(params=TASKS)
def task_env(request, envs):
    """(task name, env) of the three registered tasks, reset to a fresh start."""
    return request.param, envs(request.param)


# ---------------------------------------------------------------------------------------- helpers
def f64(x) -> np.ndarray:
    return (x.numpy() if hasattr(x, "numpy") else np.asarray(x)).astype(np.float64)


def delay_of(env) -> torch.Tensor:
    return wp.to_torch(env.chain.action_delay)


def warm_up(env, steps: int = 8, seed: int = 0) -> None:
    """A few steps with moderate random actions (tau_prev, error terms and velocities non-zero)."""
    gen = torch.Generator().manual_seed(seed)
    for _ in range(steps):
        env.step(0.4 * (2 * torch.rand(N, D, generator=gen) - 1))


def env_params(env) -> dict[str, np.ndarray]:
    """The env's per-env randomised chain parameters (inputs of the reference)."""
    ch = env.chain
    return {"K": f64(ch.K), "lam": f64(ch.lam), "eps": f64(ch.eps), "strength": f64(ch.strength)}


def reference(spec, env, q, qd, actions, tau_prev, m_meas=None) -> dict[str, np.ndarray]:
    return chain_step(spec, q, qd, actions, tau_prev, m_meas=m_meas, **env_params(env))


def got_buffers(env) -> dict[str, np.ndarray]:
    out = {k: f64(v) for k, v in env.act.items()}
    out["penalty"] = f64(env.act_penalty)
    return out


def compare(got: dict[str, np.ndarray], want: dict[str, np.ndarray], tag: str) -> None:
    """Every buffer the reference computes (at least BUFFER_NAMES) against the env's."""
    names = set(want) - {"penalty"}
    assert BUFFER_NAMES <= names, sorted(BUFFER_NAMES - names)
    assert names <= set(got), sorted(names - set(got))
    pos = float(np.abs(want["m_pos"]).max() + np.abs(want["m_target"]).max())
    scales = {"e1": pos, "e2": pos, "enc": pos, "dtau_e": 1e6 * 0.015**2 * pos}  # float32 rounding of the angles
    for name in sorted(names) + ["penalty"]:
        assert_close32(got[name], want[name], scale=scales.get(name), rtol=1e-4, name=f"{tag}: {name}")


def joint_f(env) -> torch.Tensor:
    return wp.to_torch(env.worlds.control.joint_f).view(N, 6 + D)


def step_and_capture(env, actions: torch.Tensor) -> dict[str, np.ndarray]:
    """One env step; returns the chain inputs as they were just before it (q, qd, tau_prev and the
    actions the delay stage hands the chain: this step's clipped actions, or last step's where the env's
    delay is 1)."""
    q0, qd0 = f64(env.dof_pos), f64(env.dof_vel)
    tau_prev0 = f64(env.chain.tau_prev)
    prev_actions = env.actions.clone()
    delay = delay_of(env).clone()
    assert set(delay.tolist()) <= {0, 1}
    _, _, dones, _ = env.step(actions)
    assert not dones.any(), "an env reset during the step (its parameters were resampled)"
    clip = 5.0  # control.clip_actions
    clipped = torch.where(torch.isfinite(actions), actions, torch.zeros_like(actions)).clamp(-clip, clip)
    applied = torch.where(delay[:, None] == 0, clipped, prev_actions)
    return {"q": q0, "qd": qd0, "tau_prev": tau_prev0, "actions": f64(applied)}


def random_state(seed: int, qd_max: float = 12.0) -> dict[str, np.ndarray]:
    """Float32-representable random chain inputs (float64 arrays)."""
    rng = np.random.default_rng(seed)
    f = lambda a: a.astype(np.float32).astype(np.float64)
    return {"q": f(rng.uniform(-0.6, 0.6, (N, D))), "qd": f(rng.uniform(-qd_max, qd_max, (N, D))),
            "actions": f(rng.uniform(-1.5, 1.5, (N, D))), "tau_prev": f(rng.uniform(-40.0, 40.0, (N, D)))}


def standalone(env, s: dict[str, np.ndarray], m_meas: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """``env.chain.step`` on the state ``s`` (its tau_prev restored afterwards); the buffers and joint_f."""
    chain = env.chain
    saved = chain.tau_prev.numpy().copy()
    w = lambda a: wp.array(np.ascontiguousarray(a, dtype=np.float32), dtype=float, device="cpu")
    scratch = wp.zeros((N, D), dtype=float, device="cpu")
    chain.tau_prev.assign(s["tau_prev"].astype(np.float32))
    try:
        chain.step(w(s["q"]), w(s["qd"]), w(s["actions"]), scratch, m_meas=None if m_meas is None else w(m_meas))
        out = got_buffers(env)
        out["joint_f"] = scratch.numpy().astype(np.float64)
    finally:
        chain.tau_prev.assign(saved)
    return out


def leg_AT_q(q: np.ndarray) -> np.ndarray:
    """A^T q per leg with the coupled torque map of actuators.toml (motor angles of rigid tendons)."""
    A = PARAMS.torque_map()
    return np.einsum("ji,nlj->nli", A, q.reshape(-1, 2, M)).reshape(q.shape)


# ---------------------------------------------------------------------------------------- in the loop
def test_in_loop_chain_equals_reference(variant_env, files):
    name, env = variant_env
    warm_up(env)
    assert np.abs(f64(env.chain.tau_prev)).max() > 1.0 and np.abs(f64(env.dof_vel)).max() > 0.01
    gen = torch.Generator().manual_seed(99)
    a = 0.4 * (2 * torch.rand(N, D, generator=gen) - 1)
    a[0, 3] = 9.0  # clipped to control.clip_actions = 5
    s = step_and_capture(env, a)
    want = reference(variant_spec(name, files), env, s["q"], s["qd"], s["actions"], s["tau_prev"])
    compare(got_buffers(env), want, f"{name} in loop")
    assert torch.equal(joint_f(env)[:, 6:], env.act["tau_j"])
    np.testing.assert_array_equal(env.chain.tau_prev.numpy(), env.act["tau_m"].numpy())


def test_standalone_chain_step_equals_reference(variant_env, files):
    name, env = variant_env
    warm_up(env, seed=1)
    s = random_state(7)
    got = standalone(env, s)
    want = reference(variant_spec(name, files), env, s["q"], s["qd"], s["actions"], s["tau_prev"])
    compare(got, want, f"{name} stand-alone")
    np.testing.assert_array_equal(got["joint_f"], got["tau_j"])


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
    default = [ROBOT.default_angle(leg, j) for leg in LEGS for j in JOINTS]
    np.testing.assert_allclose(env.chain.q_default.numpy(), default, atol=1e-7)
    assert env.chain.spec.use.control_type == "P"
    # a zero action at the default pose, at rest, with no torque memory commands no torque
    s = {"q": np.tile(np.asarray(default, dtype=np.float32).astype(np.float64), (N, 1)), "qd": np.zeros((N, D)),
         "actions": np.zeros((N, D)), "tau_prev": np.zeros((N, D))}
    got = standalone(env, s)
    np.testing.assert_allclose(got["tau_cmd"], 0.0, atol=1e-3)
    np.testing.assert_allclose(got["q_target"], s["q"], atol=1e-6)


def test_clip_mode_and_transmission_per_task(task_env):
    name, env = task_env
    A = env.chain.transmission.A_np  # (legs, M, M)
    spec = env.chain.spec
    assert A.shape == (2, M, M)
    assert spec.safe_mode == PARAMS.bound_mode
    if name == "biped_jump_direct":
        np.testing.assert_array_equal(A, np.stack([np.eye(M)] * 2))
        assert not env.chain.lam.numpy().any() and not spec.apply_err and spec.use.elastic == "none"
        assert spec.clip_mode == PARAMS.bound_mode
        warm_up(env, steps=3, seed=5)
        assert not env.act["enc"].any()  # rigid encoders: no simulated stretch
    else:
        np.testing.assert_allclose(A, np.stack([PARAMS.torque_map()] * 2), rtol=1e-12)
        assert spec.apply_err and spec.use.elastic == "residual"
        want_clip = "static" if name == "biped_jump_static" else PARAMS.bound_mode
        assert spec.clip_mode == want_clip
        warm_up(env, steps=3, seed=5)
        enc = env.act["enc"].numpy()
        assert not enc[:, [0, 1, 2, 5, 6, 7]].any()  # no tendon on the hips
        assert np.abs(enc[:, KNEE + ANKLE]).max() > 0  # K randomised away from the nominal: residual stretch


def test_clip_bound_per_task(task_env, files):
    """static: the clip bound is the peak joint torque k * tau_pk regardless of speed; the dynamic
    tasks clip at the velocity-dependent safe bound (equal to tau_j_safe)."""
    name, env = task_env
    peak_j = np.tile(PARAMS.k * PARAMS.peak_torque, (N, 2))
    warm_up(env, steps=5, seed=3)
    b = env.act["b_j_clip"].numpy()
    safe = env.act["tau_j_safe"].numpy()
    if name == "biped_jump_static":
        np.testing.assert_allclose(b, peak_j, rtol=1e-6)
        np.testing.assert_allclose(env.act["b_j_clip_lo"].numpy(), -peak_j, rtol=1e-6)
    else:
        np.testing.assert_array_equal(b, safe)
        np.testing.assert_array_equal(env.act["b_j_clip_lo"].numpy(), env.act["tau_j_safe_lo"].numpy())
    assert (safe <= peak_j + 1e-4).all()
    np.testing.assert_array_equal(env.act["tau_j_safe_lo"].numpy(), -safe)  # paper: a symmetric bound
    # at speed the dynamic bound drops well below the peak torque: only the static clip ignores it
    s = random_state(21, qd_max=25.0)
    got = standalone(env, s)
    want = reference(build_spec(name), env, s["q"], s["qd"], s["actions"], s["tau_prev"])
    assert_close32(got["tau_j_safe"], want["tau_j_safe"], rtol=1e-4, name="tau_j_safe")
    assert_close32(got["b_j_clip"], want["b_j_clip"], rtol=1e-4, name="b_j_clip")
    assert_close32(got["tau_m_bound"], want["tau_m_bound"], rtol=1e-4, name="tau_m_bound")
    assert (peak_j - got["tau_j_safe"]).max() > 10.0
    if name == "biped_jump_static":
        np.testing.assert_allclose(got["b_j_clip"], peak_j, rtol=1e-6)
        # the static clip is what a dynamic-clip spec would NOT give
        dyn = reference(build_spec(name, clip_mode=None), env, s["q"], s["qd"], s["actions"], s["tau_prev"])
        assert np.abs(got["b_j_clip"] - dyn["b_j_clip"]).max() > 10.0
    else:
        np.testing.assert_array_equal(got["b_j_clip"], got["tau_j_safe"])
        assert np.abs(got["b_j_clip"] - peak_j).max() > 10.0


def test_applied_torques_follow_clip_strength_attenuation_and_map(task_env):
    """tau_m = clip(tau_cmd, +-tau_m_bound) * strength * (1 - lambda) (coupled; no attenuation in the
    direct model) and tau_j = A tau_m per leg (A = I for the direct model)."""
    name, env = task_env
    warm_up(env, steps=3, seed=4)
    a = {k: v.numpy().astype(np.float64) for k, v in env.act.items()}
    att = np.ones((N, D)) if name == "biped_jump_direct" else 1.0 - env.chain_lam.numpy()
    np.testing.assert_allclose(a["u"], np.clip(a["tau_cmd"], a["tau_m_bound_lo"], a["tau_m_bound"]), rtol=1e-6, atol=1e-6)
    want_m = np.clip(a["tau_cmd"], a["tau_m_bound_lo"], a["tau_m_bound"]) * f64(env.chain.strength) * att
    np.testing.assert_allclose(a["tau_m"], want_m, rtol=1e-5, atol=1e-5)
    A = np.eye(M) if name == "biped_jump_direct" else PARAMS.torque_map()
    want_j = np.einsum("ij,nlj->nli", A, a["tau_m"].reshape(N, 2, M)).reshape(N, D)
    np.testing.assert_allclose(a["tau_j"], want_j, rtol=1e-5, atol=1e-4)
    np.testing.assert_array_equal(a["tau_j_meas"], a["tau_j"])  # no sensor effect
    if name == "biped_jump_direct":
        assert not a["dtau"].any()  # no error model
    else:
        assert np.abs(a["dtau"]).max() > 0


# ---------------------------------------------------------------------------------------- actuator file / overrides
def test_inscribed_box_mapping_reaches_the_chain(envs, files):
    """box_mapping = "inscribed" in the actuator file: the env's motor-space bound is the inscribed
    mapping of the test's spec, and not the "abs" one of actuators.toml."""
    env = envs("inscribed")
    spec_in = variant_spec("inscribed", files)
    spec_abs = build_spec("biped_jump")
    assert spec_in.mapping == "inscribed" and spec_abs.mapping == "abs"
    warm_up(env, seed=6)
    s = step_and_capture(env, 0.4 * torch.ones(N, D))
    got = env.act["tau_m_bound"].numpy()
    want = reference(spec_in, env, s["q"], s["qd"], s["actions"], s["tau_prev"])["tau_m_bound"]
    other = reference(spec_abs, env, s["q"], s["qd"], s["actions"], s["tau_prev"])["tau_m_bound"]
    assert_close32(got, want, rtol=1e-4, name="tau_m_bound (inscribed)")
    assert np.abs(want - other).max() > 5.0 and np.abs(got - other).max() > 5.0
    # stand-alone on a random state as well
    st = random_state(8)
    got = standalone(env, st)["tau_m_bound"]
    want = reference(spec_in, env, st["q"], st["qd"], st["actions"], st["tau_prev"])["tau_m_bound"]
    other = reference(spec_abs, env, st["q"], st["qd"], st["actions"], st["tau_prev"])["tau_m_bound"]
    assert_close32(got, want, rtol=1e-4, name="tau_m_bound (inscribed, stand-alone)")
    assert np.abs(got - other).max() > 5.0


@pytest.mark.parametrize("mode", ["power_conserving", "dc_motor"])
def test_bound_mode_override_reaches_the_chain(envs, files, mode):
    """actuator.bound_mode overrides the file's bound mode ("paper"): tau_j_safe (and the clip bound,
    clip_mode None = the robot's mode) follow the overriding mode."""
    assert PARAMS.bound_mode == "paper"
    env = envs(mode)
    spec = variant_spec(mode, files)
    spec_default = build_spec("biped_jump")
    assert spec.safe_mode == spec.clip_mode == mode and spec_default.safe_mode == "paper"
    # in the loop
    warm_up(env, seed=9)
    s = step_and_capture(env, 0.4 * torch.ones(N, D))
    got = env.act["tau_j_safe"].numpy()
    want = reference(spec, env, s["q"], s["qd"], s["actions"], s["tau_prev"])
    assert_close32(got, want["tau_j_safe"], rtol=1e-4, name=f"tau_j_safe ({mode})")
    assert_close32(env.act["b_j_clip"].numpy(), want["b_j_clip"], rtol=1e-4, name=f"b_j_clip ({mode})")
    # stand-alone at speed, where the modes differ by many N*m
    st = random_state(10, qd_max=15.0)
    got = standalone(env, st)
    want = reference(spec, env, st["q"], st["qd"], st["actions"], st["tau_prev"])
    default = reference(spec_default, env, st["q"], st["qd"], st["actions"], st["tau_prev"])
    assert_close32(got["tau_j_safe"], want["tau_j_safe"], rtol=1e-4, name=f"tau_j_safe ({mode}, stand-alone)")
    assert_close32(got["b_j_clip"], want["b_j_clip"], rtol=1e-4, name=f"b_j_clip ({mode}, stand-alone)")
    for end in ("tau_j_safe_lo", "b_j_clip_lo", "tau_m_bound_lo", "tau_m_bound"):
        assert_close32(got[end], want[end], rtol=1e-4, name=f"{end} ({mode}, stand-alone)")
    assert np.abs(want["tau_j_safe"] - default["tau_j_safe"]).max() > 10.0
    assert np.abs(got["tau_j_safe"] - default["tau_j_safe"]).max() > 10.0
    if mode == "dc_motor":  # the four-quadrant line: the lower end is not the negated upper end
        assert np.abs(got["tau_j_safe_lo"] + got["tau_j_safe"]).max() > 10.0
        assert np.abs(want["tau_j_safe_lo"] - default["tau_j_safe_lo"]).max() > 10.0
    else:
        np.testing.assert_array_equal(got["tau_j_safe_lo"], -got["tau_j_safe"])


def test_ankle_pulley_radius_comes_from_the_file(envs, files):
    """The ankle's dtau_e uses the ankle's own motor pulley radius from the file: in the loop it matches
    the reference built from that file; on the same measured motor angles, a file with another ankle
    r_m changes the ankle's dtau_e and leaves the knee's alone."""
    env_rm = envs("ankle_r_m")
    spec_rm = variant_spec("ankle_r_m", files)
    spec = build_spec("biped_jump")
    np.testing.assert_array_equal(spec_rm.r_m[ANKLE], [ANKLE_R_M] * 2)
    np.testing.assert_array_equal(spec.r_m[ANKLE], [0.015] * 2)
    # in the loop: the ankle's dtau_e is the reference's with r_m from the file
    warm_up(env_rm, seed=12)
    s = step_and_capture(env_rm, 0.3 * torch.ones(N, D))
    got = env_rm.act["dtau_e"].numpy()
    want = reference(spec_rm, env_rm, s["q"], s["qd"], s["actions"], s["tau_prev"])["dtau_e"]
    nominal = reference(spec, env_rm, s["q"], s["qd"], s["actions"], s["tau_prev"])["dtau_e"]
    scale = float(np.abs(want[:, ANKLE]).max())
    assert scale > 0.1
    assert_close32(got[:, ANKLE], want[:, ANKLE], scale=scale, rtol=1e-3, name="ankle dtau_e")
    assert np.abs(nominal[:, ANKLE] - want[:, ANKLE]).max() > 0.05 * scale
    # stand-alone on the same measured motor angles and the same K in both envs
    env = envs("biped_jump")
    st = random_state(13)
    rng = np.random.default_rng(14)
    m_meas = (leg_AT_q(st["q"]) + rng.uniform(-0.05, 0.05, (N, D))).astype(np.float32).astype(np.float64)
    K = (PARAMS.K * np.array([0.85, 1.0, 1.1, 1.2])).astype(np.float32)
    saved = {e: e.chain.K.numpy().copy() for e in (env, env_rm)}
    try:
        for e in (env, env_rm):
            e.chain.K.assign(K)
        got_rm = standalone(env_rm, st, m_meas=m_meas)["dtau_e"]
        got = standalone(env, st, m_meas=m_meas)["dtau_e"]
        want_rm = reference(spec_rm, env_rm, st["q"], st["qd"], st["actions"], st["tau_prev"], m_meas=m_meas)["dtau_e"]
        want = reference(spec, env, st["q"], st["qd"], st["actions"], st["tau_prev"], m_meas=m_meas)["dtau_e"]
    finally:
        for e, k in saved.items():
            e.chain.K.assign(k)
    scale = float(np.abs(want).max())
    assert scale > 1.0
    assert_close32(got_rm, want_rm, scale=scale, rtol=1e-4, name="dtau_e (ankle r_m file)")
    assert_close32(got, want, scale=scale, rtol=1e-4, name="dtau_e (actuators.toml)")
    assert np.abs(got_rm[:, ANKLE] - got[:, ANKLE]).min() > 1e-3 * scale  # every env's ankle changes
    np.testing.assert_array_equal(got_rm[:, KNEE], got[:, KNEE])  # the knee's does not
    np.testing.assert_array_equal(got_rm[:, [0, 1, 2, 5, 6, 7]], 0.0)  # no tendon on the hips


def test_plant_file_effects_reach_the_chain(envs):
    """actuator.file = "plant_hidden_effects.toml": the chain simulates the plant's effects (joint "*":
    every joint it applies to; the tendon effect on the knee and ankle motors), and its joint torques
    differ from the nominal env's on the same states, parameters and actions."""
    plant = envs("plant")
    effects = plant.chain.spec.effects
    assert len(effects) == 34
    assert collections.Counter(e.name for e in effects) == {"dead_zone": 10, "coulomb_viscous": 10,
                                                             "tendon_stiffness": 4, "delay": 10}
    cols = lambda name: sorted(e.joint for e in effects if e.name == name)
    assert cols("tendon_stiffness") == sorted(KNEE + ANKLE)
    for name in ("dead_zone", "coulomb_viscous", "delay"):
        assert cols(name) == list(range(D)), name
    # the plant file's numbers (coulomb_viscous' width v_c is not in the file: its default, 0.05 rad/s)
    values = {"dead_zone": {"delta": 1.0}, "coulomb_viscous": {"F_c": 2.0, "b": 0.3, "v_c": 0.05},
              "tendon_stiffness": {"s": 0.8}, "delay": {"d": 0.02}}
    for e in effects:
        want = values[e.name]
        assert {p.name: float(v) for p, v in zip(e.effect.params, e.theta)} == pytest.approx(want), e.name
    assert plant.setup.actuator_file == PLANT.resolve()
    assert not envs("biped_jump").chain.spec.effects and not envs("twin").chain.spec.effects

    nominal, twin = envs("biped_jump"), envs("twin")
    sync(plant, (nominal, twin))
    gen = torch.Generator().manual_seed(15)
    diff = []
    for i in range(6):
        a = 0.5 * (2 * torch.rand(N, D, generator=gen) - 1)
        for e in (plant, nominal, twin):
            _, _, dones, _ = e.step(a)
            assert not dones.any()
        jp, jn, jt = joint_f(plant)[:, 6:], joint_f(nominal)[:, 6:], joint_f(twin)[:, 6:]
        assert torch.isfinite(jp).all()
        torch.testing.assert_close(jt, jn, rtol=1e-5, atol=1e-4)  # the comparison itself is fair
        diff.append(float((jp - jn).abs().max()))
    assert max(diff[2:]) > 1.0, diff


def sync(src, dsts) -> None:
    """Give the envs ``dsts`` the state and per-env chain parameters of ``src`` (all freshly reset)."""
    for d in dsts:
        np.testing.assert_array_equal(d.dr.friction.numpy(), src.dr.friction.numpy())  # same seed: same start-up
        np.testing.assert_array_equal(d.dr.added_mass.numpy(), src.dr.added_mass.numpy())
        d.joint_q.copy_(src.joint_q)
        d.joint_qd.copy_(src.joint_qd)
        for name in ("K", "lam", "eps", "strength", "action_delay", "tau_prev"):
            getattr(d.chain, name).assign(getattr(src.chain, name).numpy())


# ---------------------------------------------------------------------------------------- non-finite actions
def policy_slice(term: str) -> slice:
    i = 0
    for name, width in POLICY:
        if name == term:
            return slice(i, i + width)
        i += width
    raise KeyError(term)


def test_nonfinite_actions_never_reach_the_joints(envs, files):
    """A NaN / inf action entry is replaced by 0 before the chain: joint_f stays finite and equals what
    a zero action in that entry gives (the NumPy reference), the observed action shows 0 there, and
    env.nonfinite_action_steps counts the env-steps (not the entries) that had one."""
    env = envs("biped_jump")
    spec = build_spec("biped_jump")
    assert env.cfg.observations.policy == tuple(n for n, _ in POLICY)
    warm_up(env, steps=4, seed=16)
    count0 = float(env.nonfinite_action_steps)
    log = env.extras["log"]["/actuator/nonfinite_action_steps"]
    gen = torch.Generator().manual_seed(17)
    bad_entries = [((0, 3), float("nan")), ((0, 8), float("inf")), ((1, 7), float("-inf")), ((2, 0), float("nan"))]
    plans = [(bad_entries, 3), ([], 0), ([((3, 4), float("inf"))], 1)]  # (entries, env-steps they add)
    total = count0
    for entries, adds in plans:
        a = 0.4 * (2 * torch.rand(N, D, generator=gen) - 1)
        for (e, c), v in entries:
            a[e, c] = v
        s = step_and_capture(env, a)  # applied actions: non-finite -> 0, then clip and delay
        jf = joint_f(env)[:, 6:].numpy()
        assert np.isfinite(jf).all()
        for name in ("tau_cmd", "tau_m", "tau_j", "tau_j_safe", "q_target"):
            assert np.isfinite(env.act[name].numpy()).all(), name
        want = reference(spec, env, s["q"], s["qd"], s["actions"], s["tau_prev"])
        assert_close32(jf, want["tau_j"], rtol=1e-4, name="joint_f vs a zero action")
        compare(got_buffers(env), want, "non-finite actions")
        for (e, c), _ in entries:
            assert float(env.actions[e, c]) == 0.0
        obs = env.get_observations()
        np.testing.assert_array_equal(obs["policy"][:, policy_slice("actions")].numpy(), env.actions.numpy())
        for (e, c), _ in entries:
            assert float(obs["policy"][e, policy_slice("actions")][c]) == 0.0
        total += adds
        assert float(env.nonfinite_action_steps) == total
        assert float(log) == total
    assert total == count0 + 4  # env-steps, not entries (the first step had 4 entries in 3 envs)
