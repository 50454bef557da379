"""The fused actuator chain (one launch per substep) against ``chain_ref`` and hand-derived cases:
P and T control, coupled and direct models, elastic modes, clip modes, per-env parameters,
the soft-limit penalty, masked resets and input validation."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch
import warp as wp
from conftest import N_ENVS, NUM_LEGS, D, M, assert_close32, to_wp

from legged_tendon.kernels import ActuatorChain, ChainConfig
from legged_tendon.kernels.chain import BUFFERS
from legged_tendon.kernels.chain_ref import actuator_chain_ref

KNEE = 3
T_SCALE = (60.0,) * M  # N*m per unit action in T mode: commands reach the bounds


def make_chain(params, device, n=N_ENVS, **cfg) -> ActuatorChain:
    if cfg.get("control_type") == "T" and "action_scale" not in cfg:
        cfg["action_scale"] = T_SCALE
    return ActuatorChain(params, ChainConfig(**cfg), n, NUM_LEGS, device)


def randomise_env_params(chain: ActuatorChain, rng: np.random.Generator) -> None:
    n = chain.num_envs
    chain.set_env_params(K=rng.uniform(3e5, 1e6, size=n), lam=rng.uniform(0.05, 0.1, size=(n, D)),
                         eps=rng.uniform(0.01, 0.1, size=n), strength=rng.uniform(0.8, 1.2, size=(n, D)))


def random_state(rng: np.random.Generator, n: int = N_ENVS) -> dict[str, np.ndarray]:
    return {"q": rng.uniform(-1.0, 1.0, size=(n, D)), "qd": rng.uniform(-15.0, 15.0, size=(n, D)),
            "actions": rng.uniform(-1.5, 1.5, size=(n, D)), "tau_prev": rng.uniform(-50.0, 50.0, size=(n, D))}


def step(chain: ActuatorChain, s: dict[str, np.ndarray], device: str, m_meas: np.ndarray | None = None):
    """Run one step from state ``s``; returns (buffers, penalty, joint_f) as float64 arrays."""
    chain.tau_prev.assign(s["tau_prev"].astype(np.float32))
    joint_f = wp.zeros((chain.num_envs, D), dtype=float, device=device)
    chain.step(to_wp(s["q"], device), to_wp(s["qd"], device), to_wp(s["actions"], device), joint_f,
               m_meas=None if m_meas is None else to_wp(m_meas, device))
    bufs = {k: v.numpy().astype(np.float64) for k, v in chain.buffers.items()}
    return bufs, chain.penalty.numpy().astype(np.float64), joint_f.numpy().astype(np.float64)


def reference(chain: ActuatorChain, s: dict[str, np.ndarray], m_meas: np.ndarray | None = None):
    f = {k: v.astype(np.float32).astype(np.float64) for k, v in s.items()}
    mm = None if m_meas is None else m_meas.astype(np.float32).astype(np.float64)
    return actuator_chain_ref(chain, f["q"], f["qd"], f["actions"], f["tau_prev"], m_meas=mm)


def compare(got: dict, pen: np.ndarray, want: dict, tag: str) -> None:
    # e1, e2 are differences of encoder-implied angles: float32 rounding scales with the angles,
    # not with the (possibly zero) difference; dtau_e is e1 times K r^2 (<= 1e6 N/m * (0.015 m)^2)
    pos = float(np.abs(want["m_pos"]).max() + np.abs(want["m_target"]).max())
    scales = {"e1": pos, "e2": pos, "dtau_e": 1e6 * 0.015**2 * pos}
    for name in BUFFERS:
        assert_close32(got[name], want[name], scale=scales.get(name), rtol=1e-4, name=f"{tag}: {name}")
    assert_close32(pen, want["penalty"], rtol=1e-4, name=f"{tag}: penalty")


# ---------------------------------------------------------------------------------------- vs reference
CASES = list(itertools.product(("P", "T"), ("coupled", "direct"), ("none", "stretch", "residual"),
                               (None, "static")))


@pytest.mark.parametrize("control_type, model, elastic, clip_mode", CASES)
def test_fused_chain_matches_reference(params, device, rng, control_type, model, elastic, clip_mode):
    chain = make_chain(params, device, control_type=control_type, model=model, elastic=elastic, clip_mode=clip_mode)
    randomise_env_params(chain, rng)
    s = random_state(rng)
    got, pen, joint_f = step(chain, s, device)
    want = reference(chain, s)
    compare(got, pen, want, f"{control_type}/{model}/{elastic}/{clip_mode}")
    np.testing.assert_array_equal(joint_f, got["tau_j"])
    np.testing.assert_array_equal(chain.tau_prev.numpy(), got["tau_m"].astype(np.float32))
    # the random batch reaches the clip bound in some envs and stays inside it in others
    clipped = np.abs(got["tau_cmd"]) > got["tau_m_bound"]
    assert clipped.any() and (~clipped).any()


@pytest.mark.parametrize("bound_mode, box_mapping, delta_sign", [
    ("power_conserving", "inscribed", "signed"), ("dc_motor", "abs", "signed"), ("static", "inscribed", "abs"),
    ("paper", "inscribed", "abs")])
def test_fused_chain_bound_variants(params, device, rng, bound_mode, box_mapping, delta_sign):
    p = params.replace(bound_mode=bound_mode, box_mapping=box_mapping, delta_sign=delta_sign)
    for control_type in ("P", "T"):
        chain = make_chain(p, device, control_type=control_type)
        randomise_env_params(chain, rng)
        s = random_state(rng)
        got, pen, _ = step(chain, s, device)
        compare(got, pen, reference(chain, s), f"{bound_mode}/{box_mapping}/{delta_sign}/{control_type}")


def test_measured_motor_positions(params, device, rng):
    """Replay path: m_meas replaces the simulated encoders."""
    chain = make_chain(params, device, control_type="P")
    randomise_env_params(chain, rng)
    s = random_state(rng)
    m_meas = rng.uniform(-3.0, 3.0, size=(N_ENVS, D))
    got, pen, _ = step(chain, s, device, m_meas=m_meas)
    np.testing.assert_allclose(got["m_pos"], m_meas.astype(np.float32))
    compare(got, pen, reference(chain, s, m_meas=m_meas), "m_meas")


# ---------------------------------------------------------------------------------------- hand-derived
def test_p_mode_is_joint_impedance(params, device, rng):
    """Motor-space PD through A^-1 diag(kp) A^-T gives tau_j = kp (q_t - q) - kd qd exactly (rigid
    tendon, no attenuation, command inside the bound)."""
    kp, kd = (150.0, 120.0, 90.0, 200.0, 80.0), (4.0, 3.0, 2.0, 5.0, 1.0)
    default_q = (-0.4, 0.0, 0.0, 0.8, -0.4)
    chain = make_chain(params, device, n=256, control_type="P", elastic="none", apply_motor_error=False, kp=kp,
                       kd=kd, default_q=default_q, action_scale=(0.25,) * M)
    chain.set_env_params(lam=np.zeros((256, D)))
    q = np.tile(default_q, NUM_LEGS) + rng.uniform(-0.05, 0.05, size=(256, D))
    s = {"q": q, "qd": rng.uniform(-0.5, 0.5, size=(256, D)), "actions": rng.uniform(-0.2, 0.2, size=(256, D)),
         "tau_prev": np.zeros((256, D))}
    got, pen, joint_f = step(chain, s, device)
    q_t = np.tile(default_q, NUM_LEGS) + 0.25 * s["actions"]
    want = np.tile(kp, NUM_LEGS) * (q_t - q) - np.tile(kd, NUM_LEGS) * s["qd"]
    assert np.all(np.abs(got["tau_cmd"]) < 0.95 * got["tau_m_bound"])  # nothing clipped, no penalty
    np.testing.assert_allclose(joint_f, want, atol=2e-4)
    np.testing.assert_array_equal(pen, 0.0)
    # the motor stiffness matrix: tau_m = A^-1 diag(kp) A^-T (theta_t - theta_m)
    A = params.torque_map()
    K_m = np.linalg.inv(A) @ np.diag(kp) @ np.linalg.inv(A).T
    for e in range(4):
        th_t, th_m = q_t[e, :M] @ A, q[e, :M] @ A
        th_d = s["qd"][e, :M] @ A
        tau_m = K_m @ (th_t - th_m) - np.linalg.inv(A) @ np.diag(kd) @ np.linalg.inv(A).T @ th_d
        np.testing.assert_allclose(got["tau_m"][e, :M], tau_m, atol=2e-4)


def test_t_mode_applies_attenuated_motor_torques(params, device, rng):
    chain = make_chain(params, device, n=128, control_type="T", action_scale=(1.0,) * M)
    lam = np.full((128, D), 0.08)
    strength = rng.uniform(0.9, 1.1, size=(128, D))
    chain.set_env_params(lam=lam, strength=strength)
    s = {"q": np.zeros((128, D)), "qd": np.zeros((128, D)), "actions": rng.uniform(-5.0, 5.0, size=(128, D)),
         "tau_prev": np.zeros((128, D))}
    got, pen, joint_f = step(chain, s, device)
    tau_m = s["actions"] * strength * (1.0 - lam)  # |5| N*m is far inside every motor bound at rest
    A = params.torque_map()
    np.testing.assert_allclose(got["tau_m"], tau_m, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(joint_f, tau_m @ np.kron(np.eye(NUM_LEGS), A.T), rtol=1e-5, atol=1e-4)
    np.testing.assert_array_equal(pen, 0.0)


def test_direct_model_clips_at_joint_peak_and_penalty_is_linear(params, device):
    """Direct model at rest: A = I, no error model, bound = k * motor peak = [150, 100, 50, 180, 100] N*m.
    Left knee commanded 200 N*m: clipped to 180, penalty 200 - 0.95 * 180 = 29 N*m on the left leg."""
    chain = make_chain(params, device, n=2, control_type="T", model="direct", action_scale=(1.0,) * M)
    actions = np.array([[0, 0, 0, 200.0, 0] + [0.0] * M, [-1000.0] * D])
    s = {"q": np.zeros((2, D)), "qd": np.zeros((2, D)), "actions": actions, "tau_prev": np.zeros((2, D))}
    got, pen, joint_f = step(chain, s, device)
    peak_j = np.tile([150.0, 100.0, 50.0, 180.0, 100.0], NUM_LEGS)
    np.testing.assert_allclose(got["tau_m_bound"], np.tile(peak_j, (2, 1)), rtol=1e-6)
    np.testing.assert_allclose(joint_f[0, KNEE], 180.0, rtol=1e-6)
    np.testing.assert_allclose(joint_f[1], -peak_j, rtol=1e-6)
    np.testing.assert_allclose(pen[0], [29.0, 0.0], rtol=1e-5)
    np.testing.assert_allclose(pen[1], (1000.0 - 0.95 * peak_j).reshape(NUM_LEGS, M).sum(1), rtol=1e-5)
    np.testing.assert_array_equal(got["e1"], 0.0)
    np.testing.assert_array_equal(got["dtau_e"], 0.0)


def test_static_clip_mode_uses_peak_only(params, device, rng):
    chain = make_chain(params, device, n=64, control_type="T", clip_mode="static")
    s = random_state(rng, 64)
    got, _, _ = step(chain, s, device)
    np.testing.assert_allclose(got["b_j_clip"], np.tile(params.k * params.peak_torque, (64, NUM_LEGS)), rtol=1e-6)
    assert np.any(got["tau_j_safe"] < 0.9 * got["b_j_clip"])  # the metric bound stays the dynamic one


def test_stretch_mode_error_equals_whole_motor_torque(params, device, rng):
    """Uncoupled (J = I), elastic="stretch", quasi-static tendon: the encoders read theta_m = k q +
    tau_m/(K r^2), so e1 = tau_m/(k K r^2) and K e1 r^2 = tau_m / k: k * dtau_e is the whole knee motor
    torque. elastic="residual" at the nominal K sees no stretch (dtau_e = 0)."""
    p = params.replace(coupling_block=np.eye(3))
    s = random_state(rng, 64)
    stretch = make_chain(p, device, n=64, control_type="T", elastic="stretch")
    got, _, _ = step(stretch, s, device)
    for leg in range(NUM_LEGS):
        kn = leg * M + KNEE
        np.testing.assert_allclose(3.0 * got["dtau_e"][:, kn], s["tau_prev"][:, kn], rtol=1e-4, atol=1e-3)
    residual = make_chain(p, device, n=64, control_type="T", elastic="residual")
    got, _, _ = step(residual, s, device)
    np.testing.assert_allclose(got["dtau_e"], 0.0, atol=1e-4)


def test_compliance_per_elastic_mode(params, device):
    """c = 1/(K r^2) (stretch) or 1/(K r^2) - 1/(K_nom r^2) (residual) on tendon joints, 0 on hips."""
    K = np.array([6.5e5, 1.3e6, 3.25e5])
    r2 = 0.015**2
    want_tendon = {"none": [0.0, 0.0, 0.0],
                   "stretch": [1 / (6.5e5 * r2), 1 / (1.3e6 * r2), 1 / (3.25e5 * r2)],
                   "residual": [0.0, -1 / (1.3e6 * r2), 1 / (6.5e5 * r2)]}
    for elastic, want in want_tendon.items():
        chain = make_chain(params, device, n=3, elastic=elastic)
        chain.set_env_params(K=K)
        c = chain.compliance.numpy()
        for leg in range(NUM_LEGS):
            for j in (KNEE, KNEE + 1):
                np.testing.assert_allclose(c[:, leg * M + j], want, rtol=1e-6, atol=1e-12)
            np.testing.assert_array_equal(c[:, leg * M:leg * M + 3], 0.0)
        np.testing.assert_allclose(chain.K.numpy(), K, rtol=1e-7)


# ---------------------------------------------------------------------------------------- state
def test_reset_zeroes_only_masked_rows(params, device):
    chain = make_chain(params, device, n=6)
    ones = np.arange(1, 6 * D + 1, dtype=np.float32).reshape(6, D)
    chain.tau_prev.assign(ones)
    chain.reset(wp.array([1, 0, 1, 0, 0, 1], dtype=wp.int32, device=device))
    got = chain.tau_prev.numpy()
    np.testing.assert_array_equal(got[[0, 2, 5]], 0.0)
    np.testing.assert_array_equal(got[[1, 3, 4]], ones[[1, 3, 4]])
    chain.reset(torch.tensor([0, 1, 0, 0, 0, 0], dtype=torch.int32))
    np.testing.assert_array_equal(chain.tau_prev.numpy()[1], 0.0)
    np.testing.assert_array_equal(chain.tau_prev.numpy()[[3, 4]], ones[[3, 4]])
    chain.reset()
    np.testing.assert_array_equal(chain.tau_prev.numpy(), 0.0)
    with pytest.raises(ValueError, match="^env_mask: expected dtype int32"):
        chain.reset(wp.zeros(6, dtype=float, device=device))
    with pytest.raises(ValueError, match=r"^env_mask: expected shape \(6,\)"):
        chain.reset(wp.zeros(5, dtype=wp.int32, device=device))


# ---------------------------------------------------------------------------------------- validation
@pytest.mark.parametrize("field, value, message", [
    ("model", "ideal", "^actuator.model: expected one of"),
    ("control_type", "V", "^control.control_type: expected 'P' or 'T'"),
    ("clip_mode", "peak", "^actuator.clip_mode: expected one of"),
    ("elastic", "spring", "^actuator.elastic: expected one of"),
])
def test_invalid_chain_config(field, value, message):
    with pytest.raises(ValueError, match=message):
        ChainConfig(**{field: value})


def test_invalid_chain_arguments(params, device):
    with pytest.raises(ValueError, match="^kp: expected 5 entries"):
        make_chain(params, device, n=2, kp=(100.0,) * 4)
    chain = make_chain(params, device, n=2)
    with pytest.raises(ValueError, match=r"^K: tendon stiffness must be > 0"):
        chain.set_env_params(K=np.array([6.5e5, -1.0]))
    with pytest.raises(ValueError, match=r"^lam: expected finite values of shape \(2, 10\)"):
        chain.set_env_params(lam=np.zeros((2, 5)))
    z = wp.zeros((2, D), dtype=float, device=device)
    with pytest.raises(ValueError, match=r"^qd: expected shape \(2, 10\), got \(2, 9\)"):
        chain.step(z, wp.zeros((2, 9), dtype=float, device=device), z, z)
    with pytest.raises(ValueError, match="^actions: expected torch dtype torch.float32"):
        chain.step(z, z, torch.zeros((2, D), dtype=torch.float64), z)
    with pytest.raises(ValueError, match=r"^m_meas: expected shape \(2, 10\)"):
        chain.step(z, z, z, z, m_meas=wp.zeros((3, D), dtype=float, device=device))


def test_torch_views_zero_copy(params, device, rng):
    """torch float32 inputs (including a strided view, as the simulator's state is) work; joint_f is
    written through the shared memory."""
    chain = make_chain(params, device, n=32, control_type="P")
    s = random_state(rng, 32)
    s["tau_prev"][:] = 0.0
    full = torch.zeros((32, D + 6), dtype=torch.float32)
    full[:, 6:] = torch.from_numpy(s["q"].astype(np.float32))
    joint_f = torch.zeros((32, D), dtype=torch.float32)
    t = lambda x: torch.from_numpy(x.astype(np.float32))
    chain.step(full[:, 6:], t(s["qd"]), t(s["actions"]), joint_f)
    want = reference(chain, s)
    assert_close32(joint_f.numpy(), want["tau_j"], rtol=1e-4, name="tau_j via torch")
