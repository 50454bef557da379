"""The fused actuator chain (``actuator.warp_chain.WarpChain``, one launch per substep) against the NumPy
backend (``actuator.numpy_chain.chain_step``) and hand-derived cases: P and T control, coupled and direct
models, elastic modes (encoder compliance), clip modes, every bound mode x delta sign x box mapping (the
bound intervals [lo, hi] of the four-quadrant DC line included), the ankle's own pulley radius, per-env
parameters, the soft-limit penalty, non-finite inputs, the action stage, masked resets and input validation.

Both backends are built from an ``ActuatorSpec`` of the committed parameter file and a ``ChainUse``
written in the test; the NumPy side never reads the Warp chain's state."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch
import warp as wp
from conftest import N_ENVS, NUM_LEGS, D, M, assert_close32, to_wp
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from legged_tendon.actuator.numpy_chain import chain_step
from legged_tendon.actuator.modes import BOUND_MODES, BOX_MAPPINGS, DELTA_SIGNS
from legged_tendon.actuator.spec import ActuatorSpec, ChainUse
from legged_tendon.actuator.warp_chain import BUFFERS, WarpChain

KNEE, ANKLE = 3, 4
BOUND_PAIRS = (("tau_j_safe_lo", "tau_j_safe"), ("b_j_clip_lo", "b_j_clip"), ("tau_m_bound_lo", "tau_m_bound"))
T_SCALE = (60.0,) * M  # N*m per unit action in T mode: commands reach the bounds


def chain_use(**cfg) -> ChainUse:
    if cfg.get("control_type") == "T" and "action_scale" not in cfg:
        cfg["action_scale"] = T_SCALE
    return ChainUse(**cfg)


def make_chain(params, device, n=N_ENVS, **cfg) -> tuple[WarpChain, ChainUse]:
    """A Warp chain of ``params`` used as ``ChainUse(**cfg)``, and that use (for the reference's own spec)."""
    use = chain_use(**cfg)
    return WarpChain(ActuatorSpec.build(params, use, num_legs=NUM_LEGS), n, device), use


def f32(x: np.ndarray) -> np.ndarray:
    """float64 values exactly representable in float32 (what the device arrays hold)."""
    return np.asarray(x, dtype=np.float32).astype(np.float64)


def randomise_env_params(chain: WarpChain, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Random per-env K, lam, eps, strength written into the chain; returns the same host arrays."""
    n = chain.num_envs
    env = {"K": f32(rng.uniform(3e5, 1e6, size=n)), "lam": f32(rng.uniform(0.05, 0.1, size=(n, D))),
           "eps": f32(rng.uniform(0.01, 0.1, size=n)), "strength": f32(rng.uniform(0.8, 1.2, size=(n, D)))}
    chain.set_env_params(**env)
    return env


def random_state(rng: np.random.Generator, n: int = N_ENVS, qd_max: float = 15.0) -> dict[str, np.ndarray]:
    return {"q": rng.uniform(-1.0, 1.0, size=(n, D)), "qd": rng.uniform(-qd_max, qd_max, size=(n, D)),
            "actions": rng.uniform(-1.5, 1.5, size=(n, D)), "tau_prev": rng.uniform(-50.0, 50.0, size=(n, D))}


def with_edge_speeds(params, s: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The first rows at qd = 0, +-w_max/k (each joint's no-load speed) and beyond it (both signs)."""
    w = np.tile(params.max_speed / params.k, NUM_LEGS)
    edges = np.stack([0 * w, w, -w, 1.2 * w, -1.2 * w, 2.5 * w, -2.5 * w])
    s = {k: v.copy() for k, v in s.items()}
    s["qd"][: len(edges)] = edges
    return s


def step(chain: WarpChain, s: dict[str, np.ndarray], device: str, m_meas: np.ndarray | None = None):
    """Run one step from state ``s``; returns (buffers, penalty, joint_f) as float64 arrays."""
    chain.tau_prev.assign(s["tau_prev"].astype(np.float32))
    joint_f = wp.zeros((chain.num_envs, D), dtype=float, device=device)
    chain.step(to_wp(s["q"], device), to_wp(s["qd"], device), to_wp(s["actions"], device), joint_f,
               m_meas=None if m_meas is None else to_wp(m_meas, device))
    bufs = {k: v.numpy().astype(np.float64) for k, v in chain.buffers.items()}
    return bufs, chain.penalty.numpy().astype(np.float64), joint_f.numpy().astype(np.float64)


def reference(params, use: ChainUse, s: dict[str, np.ndarray], env: dict[str, np.ndarray] | None = None,
              m_meas: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """``chain_step`` on a spec built here from ``params`` and ``use``, on the float32-rounded state."""
    spec = ActuatorSpec.build(params, use, num_legs=NUM_LEGS)
    f = {k: f32(v) for k, v in s.items()}
    mm = None if m_meas is None else f32(m_meas)
    return chain_step(spec, f["q"], f["qd"], f["actions"], f["tau_prev"], m_meas=mm, **(env or {}))


def compare(got: dict, pen: np.ndarray, want: dict, tag: str, scales: dict | None = None) -> None:
    # e1, e2 are differences of encoder-implied angles: float32 rounding scales with the angles,
    # not with the (possibly zero) difference; dtau_e is e1 times K r^2 (<= 1e6 N/m * (0.015 m)^2)
    pos = float(np.abs(want["m_pos"]).max() + np.abs(want["m_target"]).max())
    sc = {"e1": pos, "e2": pos, "dtau_e": 1e6 * 0.015**2 * pos, **(scales or {})}
    assert set(BUFFERS) <= set(want), f"{tag}: reference lacks {set(BUFFERS) - set(want)}"
    for name in BUFFERS:
        assert_close32(got[name], want[name], scale=sc.get(name), rtol=1e-4, name=f"{tag}: {name}")
    assert_close32(pen, want["penalty"], rtol=1e-4, name=f"{tag}: penalty")
    for lo, hi in BOUND_PAIRS:  # the intervals are ordered
        assert np.all(got[lo] <= got[hi]), f"{tag}: {lo} > {hi}"
    # the clip: u = clip(tau_cmd, [lo, hi]) (no command effects here)
    np.testing.assert_array_equal(got["u"], np.clip(np.nan_to_num(got["tau_cmd"], nan=0.0, posinf=0.0, neginf=0.0),
                                                    got["tau_m_bound_lo"], got["tau_m_bound"]), err_msg=f"{tag}: u")


def leg_apply(mat: np.ndarray, x: np.ndarray) -> np.ndarray:
    """y[:, leg] = mat @ x[:, leg] for (N, L*M) x (written here, not the library's)."""
    n = x.shape[0]
    return np.einsum("ij,nlj->nli", mat, x.reshape(n, NUM_LEGS, M)).reshape(n, D)


# ---------------------------------------------------------------------------------------- vs reference
CASES = list(itertools.product(("P", "T"), ("coupled", "direct"), ("none", "stretch", "residual"),
                               (None, "static")))


@pytest.mark.parametrize("control_type, model, elastic, clip_mode", CASES)
def test_fused_chain_matches_reference(params, device, rng, control_type, model, elastic, clip_mode):
    chain, use = make_chain(params, device, control_type=control_type, model=model, elastic=elastic,
                            clip_mode=clip_mode)
    env = randomise_env_params(chain, rng)
    s = random_state(rng)
    got, pen, joint_f = step(chain, s, device)
    # the direct model has no error model: lambda is not part of it (the spec's lam is 0)
    ref_env = env if model == "coupled" else {**env, "lam": None}
    want = reference(params, use, s, ref_env)
    compare(got, pen, want, f"{control_type}/{model}/{elastic}/{clip_mode}")
    np.testing.assert_array_equal(joint_f, got["tau_j"])
    np.testing.assert_array_equal(got["tau_j_meas"], got["tau_j"])  # no sensor effects
    np.testing.assert_array_equal(chain.tau_prev.numpy(), got["tau_m"].astype(np.float32))
    if model == "direct":
        np.testing.assert_array_equal(got["dtau"], 0.0)
        np.testing.assert_array_equal(got["enc"], 0.0)
    # the random batch reaches the clip bound in some envs and stays inside it in others
    clipped = (got["tau_cmd"] > got["tau_m_bound"]) | (got["tau_cmd"] < got["tau_m_bound_lo"])
    assert clipped.any() and (~clipped).any()
    # the robot's bound mode (paper) is symmetric: the lower ends are the negated upper ends
    for lo, hi in BOUND_PAIRS:
        np.testing.assert_array_equal(got[lo], -got[hi])


@pytest.mark.parametrize("box_mapping", BOX_MAPPINGS)
@pytest.mark.parametrize("delta_sign", DELTA_SIGNS)
@pytest.mark.parametrize("bound_mode", BOUND_MODES)
def test_fused_chain_bound_variants(params, device, rng, bound_mode, box_mapping, delta_sign):
    """Every bound mode x delta sign x box mapping, P and T control, speeds up to 40 rad/s (beyond every
    motor's no-load speed) with the edge speeds 0, +-w_max/k and beyond: both ends of every bound interval
    equal the reference's. The reference's spec is built from the parameter file changed here."""
    p = params.replace(bound_mode=bound_mode, box_mapping=box_mapping, delta_sign=delta_sign)
    for control_type in ("P", "T"):
        chain, use = make_chain(p, device, control_type=control_type)
        assert (chain.spec.safe_mode, chain.spec.mapping, chain.spec.signed_delta) == (
            bound_mode, box_mapping, delta_sign == "signed")
        env = randomise_env_params(chain, rng)
        s = with_edge_speeds(p, random_state(rng, qd_max=40.0))
        got, pen, _ = step(chain, s, device)
        compare(got, pen, reference(p, use, s, env), f"{bound_mode}/{box_mapping}/{delta_sign}/{control_type}")
        if bound_mode == "dc_motor":  # intervals that do not contain 0, on both sides of it
            assert np.any(got["tau_j_safe"] < -1.0) and np.any(got["tau_j_safe_lo"] > 1.0)
            assert np.any(got["tau_m_bound"] < -1.0) and np.any(got["tau_m_bound_lo"] > 1.0)
        else:
            for lo, hi in BOUND_PAIRS:
                np.testing.assert_array_equal(got[lo], -got[hi])


def test_measured_motor_positions(params, device, rng):
    """Replay path: m_meas replaces the simulated encoders (enc = m_meas - A^T q)."""
    chain, use = make_chain(params, device, control_type="P")
    env = randomise_env_params(chain, rng)
    s = random_state(rng)
    m_meas = rng.uniform(-3.0, 3.0, size=(N_ENVS, D))
    got, pen, _ = step(chain, s, device, m_meas=m_meas)
    np.testing.assert_allclose(got["m_pos"], m_meas.astype(np.float32))
    rigid = leg_apply(params.torque_map().T, f32(s["q"]))
    assert_close32(got["enc"], f32(m_meas) - rigid, scale=float(np.abs(m_meas).max() + np.abs(rigid).max()),
                   name="enc = m_meas - A^T q")
    want = reference(params, use, s, env, m_meas=m_meas)
    compare(got, pen, want, "m_meas", scales={"enc": float(np.abs(want["m_pos"]).max() + np.abs(rigid).max())})


# ---------------------------------------------------------------------------------------- box mapping
def test_box_mapping_changes_the_motor_bound(params, device, rng):
    """abs (|A^-1| b_j) and inscribed (min_i b_j[i] / sum_j |A_ij|) give different motor bounds from the
    same joint bound box; each backend follows the file's box_mapping."""
    A = params.torque_map()
    peak_m = np.tile(params.peak_torque, NUM_LEGS)
    # at rest (qd = 0, no torque error) the joint box is b_j = k * peak (P k^2 / eps is far above it)
    b_j = params.k * params.peak_torque
    want_abs = np.minimum(np.tile(np.abs(np.linalg.inv(A)) @ b_j, NUM_LEGS), peak_m)
    rows = np.abs(A).sum(axis=1)
    ins = np.array([min(b_j[i] / rows[i] for i in range(M) if A[i, j] != 0.0) for j in range(M)])
    want_ins = np.minimum(np.tile(ins, NUM_LEGS), peak_m)
    assert np.abs(want_abs - want_ins).max() > 1.0  # the committed A tells the two mappings apart
    rest = {k: np.zeros((4, D)) for k in ("q", "qd", "tau_prev")}
    rest["actions"] = rng.uniform(-1.0, 1.0, size=(4, D))
    s = random_state(rng)
    n = N_ENVS
    env = {"K": f32(rng.uniform(3e5, 1e6, size=n)), "lam": f32(rng.uniform(0.05, 0.1, size=(n, D))),
           "eps": f32(rng.uniform(0.01, 0.1, size=n)), "strength": f32(rng.uniform(0.8, 1.2, size=(n, D)))}
    got_b, ref_b = {}, {}
    for mapping, want in (("abs", want_abs), ("inscribed", want_ins)):
        p = params.replace(box_mapping=mapping)
        chain, use = make_chain(p, device, n=4, control_type="T", elastic="none")
        got, _, _ = step(chain, rest, device)
        np.testing.assert_allclose(got["tau_m_bound"], np.tile(want, (4, 1)), rtol=1e-6, err_msg=mapping)
        np.testing.assert_allclose(reference(p, use, rest)["tau_m_bound"], np.tile(want, (4, 1)), rtol=1e-12,
                                   err_msg=f"{mapping} (NumPy)")
        # random batch: both backends, each with this mapping
        chain, use = make_chain(p, device, n=n, control_type="P")
        chain.set_env_params(**env)  # the same envs and states for both mappings
        got, pen, _ = step(chain, s, device)
        want_r = reference(p, use, s, env)
        compare(got, pen, want_r, f"box_mapping={mapping}")
        got_b[mapping], ref_b[mapping] = got["tau_m_bound"], want_r["tau_m_bound"]
    ref_diff = ref_b["abs"] - ref_b["inscribed"]
    moved = np.abs(ref_diff) > 1e-3 * np.abs(ref_b["abs"]).max()
    assert moved.mean() > 0.2, "the mapping barely changes the NumPy bound on the random batch"
    assert_close32(got_b["abs"] - got_b["inscribed"], ref_diff, scale=float(np.abs(ref_b["abs"]).max()), rtol=1e-4,
                   name="abs - inscribed")


def test_box_mapping_of_an_interval_reaches_the_kernel(params, device, rng):
    """With the DC line's intervals (not containing 0 beyond the no-load speed) the two mappings give different
    lower AND upper motor ends, each equal to the NumPy reference of a spec with that mapping (a kernel that
    ignored ``mapping``, or mapped only the upper end, fails here)."""
    s = with_edge_speeds(params, random_state(rng, qd_max=25.0))
    env = {"K": f32(rng.uniform(3e5, 1e6, size=N_ENVS)), "lam": f32(rng.uniform(0.05, 0.1, size=(N_ENVS, D))),
           "eps": f32(rng.uniform(0.01, 0.1, size=N_ENVS)), "strength": f32(rng.uniform(0.8, 1.2, size=(N_ENVS, D)))}
    got_b, ref_b = {}, {}
    for mapping in BOX_MAPPINGS:
        p = params.replace(bound_mode="dc_motor", box_mapping=mapping)
        chain, use = make_chain(p, device, control_type="T")
        chain.set_env_params(**env)
        got, pen, _ = step(chain, s, device)
        want = reference(p, use, s, env)
        compare(got, pen, want, f"dc_motor/{mapping}")
        got_b[mapping] = (got["tau_m_bound_lo"], got["tau_m_bound"])
        ref_b[mapping] = (want["tau_m_bound_lo"], want["tau_m_bound"])
    for end in (0, 1):
        diff = ref_b["abs"][end] - ref_b["inscribed"][end]
        assert np.mean(np.abs(diff) > 1.0) > 0.2, f"end {end}: the mapping barely changes the interval"
        assert_close32(got_b["abs"][end] - got_b["inscribed"][end], diff, scale=60.0, rtol=1e-4, name=f"end {end}")


# ---------------------------------------------------------------------------------------- ankle radius
def test_ankle_error_uses_its_own_pulley_radius(params, device, rng):
    """Changing only the ankle's r_m (joint 4) changes the ankle's dtau_e by K e1_a (r_a'^2 - r_a^2)
    (error_model_ref: dtau_e,a = K (e1_k r_k^2 + e1_a r_a^2), e1_a = q_hat_a - q_a + e1_k) and leaves the
    knee's (dtau_e,k = K e1_k r_k^2) alone; the encoders' compliance of the ankle uses it too."""
    r_k = float(params.r_m[KNEE])
    r_a0 = float(params.r_m[ANKLE])
    r_a1 = 0.025
    assert r_a1 != r_a0
    A = params.torque_map()
    n = N_ENVS
    s = random_state(rng, n)
    K = f32(rng.uniform(3e5, 1e6, size=n))
    q = f32(s["q"])
    m_meas = f32(leg_apply(A.T, q) + rng.uniform(-0.05, 0.05, size=(n, D)))
    q_hat = leg_apply(np.linalg.inv(A).T, m_meas)
    got_de = {}
    for r_a in (r_a0, r_a1):
        r_m = params.r_m.copy()
        r_m[ANKLE] = r_a
        p = params.replace(r_m=r_m)
        # measured encoders: e1 does not depend on the radii
        chain, use = make_chain(p, device, n=n, control_type="T")
        chain.set_env_params(K=K)
        got, _, _ = step(chain, s, device, m_meas=m_meas)
        want = reference(p, use, s, {"K": K}, m_meas=m_meas)
        for leg in range(NUM_LEGS):
            kn, an = leg * M + KNEE, leg * M + ANKLE
            e1_k = q_hat[:, kn] - q[:, kn]
            e1_a = q_hat[:, an] - q[:, an] + e1_k
            de_k = K * e1_k * r_k**2
            de_a = K * (e1_k * r_k**2 + e1_a * r_a**2)
            scale = 1e6 * r_a1**2 * float(np.abs(m_meas).max())
            for name, col, w in (("knee", kn, de_k), ("ankle", an, de_a)):
                assert_close32(got["dtau_e"][:, col], w, scale=scale, rtol=1e-5, name=f"r_a={r_a} {name} (Warp)")
                np.testing.assert_allclose(want["dtau_e"][:, col], w, rtol=1e-9, atol=1e-9,
                                           err_msg=f"r_a={r_a} {name} (NumPy)")
        got_de[r_a] = got["dtau_e"]
        # simulated encoders ("stretch"): enc = tau_prev / (K r^2) with each joint's own radius
        chain, use = make_chain(p, device, n=n, control_type="T", elastic="stretch")
        chain.set_env_params(K=K)
        got, _, _ = step(chain, s, device)
        tp = f32(s["tau_prev"])
        for leg in range(NUM_LEGS):
            for col, r in ((leg * M + KNEE, r_k), (leg * M + ANKLE, r_a)):
                want_enc = tp[:, col] / (K * r**2)
                assert_close32(got["enc"][:, col], want_enc, rtol=1e-5, name=f"r_a={r_a} enc col {col}")
        np.testing.assert_allclose(reference(p, use, s, {"K": K})["enc"], got["enc"], rtol=1e-4,
                                   atol=1e-5 * np.abs(got["enc"]).max())
    for leg in range(NUM_LEGS):
        kn, an = leg * M + KNEE, leg * M + ANKLE
        np.testing.assert_array_equal(got_de[r_a1][:, kn], got_de[r_a0][:, kn])
        e1_a = q_hat[:, an] - q[:, an] + (q_hat[:, kn] - q[:, kn])
        delta = K * e1_a * (r_a1**2 - r_a0**2)
        assert np.median(np.abs(delta)) > 0.1  # N*m: the change is not lost in rounding
        assert_close32(got_de[r_a1][:, an] - got_de[r_a0][:, an], delta, scale=1e6 * r_a1**2 * np.abs(m_meas).max(),
                       rtol=1e-5, name="ankle dtau_e change")


# ---------------------------------------------------------------------------------------- hand-derived
def test_p_mode_is_joint_impedance(params, device, rng):
    """Motor-space PD through A^-1 diag(kp) A^-T gives tau_j = kp (q_t - q) - kd qd exactly (rigid
    tendon, no attenuation, command inside the bound)."""
    kp, kd = (150.0, 120.0, 90.0, 200.0, 80.0), (4.0, 3.0, 2.0, 5.0, 1.0)
    default_q = (-0.4, 0.0, 0.0, 0.8, -0.4)
    chain, _ = make_chain(params, device, n=256, control_type="P", elastic="none", apply_motor_error=False, kp=kp,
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
    chain, _ = make_chain(params, device, n=128, control_type="T", action_scale=(1.0,) * M)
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
    chain, _ = make_chain(params, device, n=2, control_type="T", model="direct", action_scale=(1.0,) * M)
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


def test_dc_motor_clip_is_the_four_quadrant_line(params, device):
    """Direct model (A = I, motor peak = k tau_pk = 180 N*m at the knee), bound mode dc_motor, T control, no
    torque error: the knee's clip interval is the torque-speed line [-180 min(1, 1 + qd/10),
    180 min(1, 1 - qd/10)] N*m. Env 0, qd = 5 rad/s: [-180, 90]; +200 N*m -> 90 (penalty: centre -45,
    half-width 135, 200 - (-45 + 0.95 * 135) = 116.75), on the right knee -200 -> -180 (penalty
    |-200 + 45| - 128.25 = 26.75). Env 1, qd = 12 rad/s (beyond the no-load speed 10): [-180, -36]: a zero
    command is clipped to -36 (the motor can only brake there; penalty |0 + 108| - 0.95 * 72 = 39.6 per knee)."""
    p = params.replace(bound_mode="dc_motor")
    chain, _ = make_chain(p, device, n=2, control_type="T", model="direct", action_scale=(1.0,) * M)
    qd, actions = np.zeros((2, D)), np.zeros((2, D))
    qd[0, [KNEE, M + KNEE]] = 5.0
    qd[1, [KNEE, M + KNEE]] = 12.0
    actions[0, KNEE], actions[0, M + KNEE] = 200.0, -200.0
    s = {"q": np.zeros((2, D)), "qd": qd, "actions": actions, "tau_prev": np.zeros((2, D))}
    got, pen, joint_f = step(chain, s, device)
    for name in ("b_j_clip", "tau_m_bound", "tau_j_safe"):
        np.testing.assert_allclose(got[name][:, [KNEE, M + KNEE]], [[90.0, 90.0], [-36.0, -36.0]], rtol=1e-6)
        np.testing.assert_allclose(got[name + "_lo"][:, [KNEE, M + KNEE]], -180.0, rtol=1e-6)
    np.testing.assert_allclose(joint_f[0, [KNEE, M + KNEE]], [90.0, -180.0], rtol=1e-6)
    np.testing.assert_allclose(joint_f[1, [KNEE, M + KNEE]], [-36.0, -36.0], rtol=1e-6)
    np.testing.assert_allclose(pen[0], [116.75, 26.75], rtol=1e-5)
    np.testing.assert_allclose(pen[1], [39.6, 39.6], rtol=1e-5)
    # the other joints are at rest: [-k tau_pk, k tau_pk], nothing clipped
    rest = [c for c in range(D) if c % M != KNEE]
    np.testing.assert_allclose(got["tau_m_bound"][:, rest], np.tile(np.tile(p.k * p.peak_torque, NUM_LEGS)[rest], (2, 1)))
    np.testing.assert_array_equal(joint_f[:, rest], 0.0)


def test_nonfinite_inputs(params, device, rng):
    """NaN / inf in q, qd, the actions, the previous torque and a per-env eps overwritten with 0 or NaN (the
    owner may write the device arrays directly): the chain equals its reference (NaN where the reference has
    NaN), a joint with an unknown speed gets the bound [0, 0], the clipped command stays inside the motor
    interval, and joint_f stays finite."""
    n = 64
    for bound_mode, control_type in itertools.product(("paper", "dc_motor"), ("P", "T")):
        p = params.replace(bound_mode=bound_mode)
        chain, use = make_chain(p, device, n=n, control_type=control_type)
        env = randomise_env_params(chain, rng)
        s = random_state(rng, n, qd_max=25.0)
        s["qd"][0, KNEE], s["qd"][1, ANKLE + M], s["qd"][2, 0] = np.nan, np.inf, -np.inf
        s["q"][3, 1], s["q"][4, KNEE] = np.nan, np.inf
        s["actions"][5, 2], s["actions"][6, 7] = np.nan, np.inf
        s["tau_prev"][7, KNEE] = np.nan
        env["eps"][8], env["eps"][9] = 0.0, np.nan
        chain.eps.assign(env["eps"].astype(np.float32))  # bypasses set_env_params' check on purpose
        with np.errstate(invalid="ignore", over="ignore"):
            want = reference(p, use, s, env)
            got, pen, joint_f = step(chain, s, device)
        tag = f"non-finite {bound_mode}/{control_type}"
        fin = lambda x: np.abs(x[np.isfinite(x)]).max(initial=0.0)
        pos = fin(want["m_pos"]) + fin(want["m_target"])
        scales = {"e1": pos, "e2": pos, "dtau_e": 1e6 * 0.015**2 * pos}
        for name in BUFFERS:  # NaN exactly where the reference has NaN, the finite entries equal
            ok = np.isfinite(want[name])
            np.testing.assert_array_equal(np.isfinite(got[name]), ok, err_msg=f"{tag}: {name}")
            assert_close32(got[name][ok], want[name][ok], scale=scales.get(name, fin(want[name])), rtol=1e-4,
                           name=f"{tag}: {name}")
        assert np.isfinite(joint_f).all() and np.isfinite(pen).all()
        for lo, hi in BOUND_PAIRS:
            assert np.isfinite(got[lo]).all() and np.isfinite(got[hi]).all() and np.all(got[lo] <= got[hi])
        assert np.all(got["u"] <= got["tau_m_bound"]) and np.all(got["u"] >= got["tau_m_bound_lo"])
        for e, c in ((0, KNEE), (1, ANKLE + M), (2, 0)):
            assert got["tau_j_safe"][e, c] == got["tau_j_safe_lo"][e, c] == 0.0, (tag, e, c)
        np.testing.assert_array_equal(got["tau_j_safe"][8:10], 0.0)  # eps 0 / NaN: no torque allowed
        np.testing.assert_array_equal(got["b_j_clip_lo"][8:10], 0.0)
        np.testing.assert_allclose(pen[:, :], want["penalty"], rtol=1e-4, atol=1e-3)


@settings(max_examples=15, deadline=None)
@given(qd=arrays(np.float64, (8, D), elements=st.one_of(st.floats(-60.0, 60.0),
                                                        st.sampled_from([np.nan, np.inf, -np.inf]))),
       actions=arrays(np.float64, (8, D), elements=st.one_of(st.floats(-10.0, 10.0),
                                                             st.sampled_from([np.nan, np.inf]))),
       mode=st.sampled_from(BOUND_MODES), delta=st.sampled_from(DELTA_SIGNS), mapping=st.sampled_from(BOX_MAPPINGS))
def test_clipped_torque_stays_inside_the_motor_interval(params, device, qd, actions, mode, delta, mapping):
    """Any speed (NaN / inf included) and any command, every mode x delta sign x mapping: the clipped command u
    lies in [tau_m_bound_lo, tau_m_bound] and |u| <= the motor peak."""
    p = params.replace(bound_mode=mode, delta_sign=delta, box_mapping=mapping)
    chain, _ = make_chain(p, device, n=8, control_type="T")
    s = {"q": np.zeros((8, D)), "qd": qd, "actions": actions, "tau_prev": np.full((8, D), 20.0)}
    got, pen, joint_f = step(chain, s, device)
    peak = np.tile(p.peak_torque, NUM_LEGS).astype(np.float32)
    assert np.all(got["tau_m_bound_lo"] <= got["u"]) and np.all(got["u"] <= got["tau_m_bound"])
    assert np.all(np.abs(got["u"]) <= peak) and np.all(np.abs(got["tau_m_bound_lo"]) <= peak)
    assert np.isfinite(joint_f).all() and np.isfinite(pen).all()


def test_static_clip_mode_uses_peak_only(params, device, rng):
    chain, _ = make_chain(params, device, n=64, control_type="T", clip_mode="static")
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
    stretch, _ = make_chain(p, device, n=64, control_type="T", elastic="stretch")
    got, _, _ = step(stretch, s, device)
    for leg in range(NUM_LEGS):
        kn = leg * M + KNEE
        np.testing.assert_allclose(3.0 * got["dtau_e"][:, kn], s["tau_prev"][:, kn], rtol=1e-4, atol=1e-3)
    residual, _ = make_chain(p, device, n=64, control_type="T", elastic="residual")
    got, _, _ = step(residual, s, device)
    np.testing.assert_allclose(got["dtau_e"], 0.0, atol=1e-4)


def test_encoder_compliance_per_elastic_mode(params, device, rng):
    """The encoders read theta_m = A^T q + c tau_prev with c = 1/(K r^2) (stretch) or 1/(K r^2) - 1/(K_nom r^2)
    (residual) on tendon joints, 0 on hips, 0 everywhere with elastic="none" or the direct model. Checked
    through the enc and m_pos buffers (the kernel derives c from the per-env K) and ActuatorSpec.compliance."""
    K = np.array([6.5e5, 1.3e6, 3.25e5])
    r2 = 0.015**2
    want_tendon = {"none": [0.0, 0.0, 0.0],
                   "stretch": [1 / (6.5e5 * r2), 1 / (1.3e6 * r2), 1 / (3.25e5 * r2)],
                   "residual": [0.0, -1 / (1.3e6 * r2), 1 / (6.5e5 * r2)]}
    s = {"q": rng.uniform(-1.0, 1.0, size=(3, D)), "qd": np.zeros((3, D)), "actions": np.zeros((3, D)),
         "tau_prev": rng.uniform(5.0, 50.0, size=(3, D)) * rng.choice([-1.0, 1.0], size=(3, D))}
    tp = f32(s["tau_prev"])
    rigid = leg_apply(params.torque_map().T, f32(s["q"]))
    for model in ("coupled", "direct"):
        for elastic, want in want_tendon.items():
            if model == "direct":
                want = [0.0, 0.0, 0.0]
                rigid_m = f32(s["q"])  # A = I
            else:
                rigid_m = rigid
            chain, use = make_chain(params, device, n=3, model=model, elastic=elastic)
            chain.set_env_params(K=K)
            np.testing.assert_allclose(chain.K.numpy(), K, rtol=1e-7)
            got, _, _ = step(chain, s, device)
            c_want = np.zeros((3, D))
            for leg in range(NUM_LEGS):
                for j in (KNEE, ANKLE):
                    c_want[:, leg * M + j] = want
            tag = f"{model}/{elastic}"
            cmax = max(float(np.abs(c_want).max()), 1e-9)
            np.testing.assert_allclose(got["enc"], c_want * tp, rtol=1e-5, atol=1e-6 * cmax * 50.0, err_msg=tag)
            for leg in range(NUM_LEGS):  # hips: no tendon, no stretch
                np.testing.assert_array_equal(got["enc"][:, leg * M:leg * M + 3], 0.0, err_msg=tag)
            assert_close32(got["m_pos"], rigid_m + c_want * tp, rtol=1e-5, name=f"{tag}: m_pos")
            # the NumPy backend's formula, from a spec built here
            spec = ActuatorSpec.build(params, use, num_legs=NUM_LEGS)
            np.testing.assert_allclose(spec.compliance(K), c_want, rtol=1e-12, atol=1e-15, err_msg=tag)


# ---------------------------------------------------------------------------------------- action stage
def test_action_stage_zeroes_nonfinite_and_delays_per_env(params, device):
    """Non-finite actions become 0 (counted per env); each env's actions come out action_delay control
    steps late (0 before the history fills)."""
    n = 3
    chain = WarpChain(ActuatorSpec.build(params, ChainUse()), n, device, max_action_delay=2)
    chain.action_delay.assign(np.array([0, 1, 2], dtype=np.int32))
    seq = [np.full((n, D), float(t + 1)) for t in range(4)]
    seq[1][0, 2] = np.nan
    seq[1][2, [0, 5]] = np.inf
    outs = []
    for t, a in enumerate(seq):
        outs.append(chain.action_stage(to_wp(a, device)).numpy().copy())
        bad = chain.nonfinite_actions.numpy()
        np.testing.assert_array_equal(bad, [1, 0, 2] if t == 1 else [0, 0, 0])
    clean = [np.nan_to_num(a, nan=0.0, posinf=0.0, neginf=0.0) for a in seq]
    for t in range(4):
        for e, d in enumerate((0, 1, 2)):
            want = clean[t - d][e] if t >= d else np.zeros(D)
            np.testing.assert_array_equal(outs[t][e], want, err_msg=f"t={t} env={e}")


# ---------------------------------------------------------------------------------------- state
def test_reset_zeroes_only_masked_rows(params, device):
    chain = WarpChain(ActuatorSpec.build(params, ChainUse()), 6, device, max_action_delay=2)
    ones = np.arange(1, 6 * D + 1, dtype=np.float32).reshape(6, D)
    chain.tau_prev.assign(ones)
    st = np.arange(1, chain.state.size + 1, dtype=np.float32).reshape(chain.state.shape)
    chain.state.assign(st)
    hist = np.arange(1, chain.action_hist.size + 1, dtype=np.float32).reshape(chain.action_hist.shape)
    chain.action_hist.assign(hist)
    ptr0 = np.array([1, 2, 1, 2, 1, 2], dtype=np.int32)
    chain.action_ptr.assign(ptr0)
    chain.reset(wp.array([1, 0, 1, 0, 0, 1], dtype=wp.int32, device=device))
    got = chain.tau_prev.numpy()
    np.testing.assert_array_equal(got[[0, 2, 5]], 0.0)
    np.testing.assert_array_equal(got[[1, 3, 4]], ones[[1, 3, 4]])
    np.testing.assert_array_equal(chain.state.numpy()[[0, 2, 5]], 0.0)
    np.testing.assert_array_equal(chain.state.numpy()[[1, 3, 4]], st[[1, 3, 4]])
    np.testing.assert_array_equal(chain.action_hist.numpy()[[0, 2, 5]], 0.0)
    np.testing.assert_array_equal(chain.action_hist.numpy()[[1, 3, 4]], hist[[1, 3, 4]])
    np.testing.assert_array_equal(chain.action_ptr.numpy()[[0, 2, 5]], 0)
    np.testing.assert_array_equal(chain.action_ptr.numpy()[[1, 3, 4]], ptr0[[1, 3, 4]])
    chain.reset(torch.tensor([0, 1, 0, 0, 0, 0], dtype=torch.int32))
    np.testing.assert_array_equal(chain.tau_prev.numpy()[1], 0.0)
    np.testing.assert_array_equal(chain.tau_prev.numpy()[[3, 4]], ones[[3, 4]])
    chain.reset()
    np.testing.assert_array_equal(chain.tau_prev.numpy(), 0.0)
    np.testing.assert_array_equal(chain.state.numpy(), 0.0)
    np.testing.assert_array_equal(chain.action_hist.numpy(), 0.0)
    with pytest.raises(ValueError, match="^env_mask: expected dtype int32"):
        chain.reset(wp.zeros(6, dtype=float, device=device))
    with pytest.raises(ValueError, match=r"^env_mask: expected shape \(6,\)"):
        chain.reset(wp.zeros(5, dtype=wp.int32, device=device))


def test_reset_clears_the_delayed_actions(params, device):
    """After a masked reset the env's action history is empty: its delayed actions restart from 0."""
    n = 2
    chain = WarpChain(ActuatorSpec.build(params, ChainUse()), n, device, max_action_delay=1)
    chain.action_delay.assign(np.array([1, 1], dtype=np.int32))
    chain.action_stage(to_wp(np.full((n, D), 0.7), device))
    chain.reset(wp.array([1, 0], dtype=wp.int32, device=device))
    out = chain.action_stage(to_wp(np.full((n, D), 0.3), device)).numpy()
    np.testing.assert_array_equal(out[0], 0.0)
    np.testing.assert_allclose(out[1], 0.7, rtol=1e-7)


# ---------------------------------------------------------------------------------------- validation
@pytest.mark.parametrize("field, value, message", [
    ("model", "ideal", "^actuator.model: expected one of"),
    ("control_type", "V", r"^control.control_type: expected one of \('P', 'T'\)"),
    ("clip_mode", "peak", "^actuator.clip_mode: expected one of"),
    ("elastic", "spring", "^actuator.elastic: expected one of"),
])
def test_invalid_chain_use(field, value, message):
    with pytest.raises(ValueError, match=message):
        ChainUse(**{field: value})


def test_invalid_chain_arguments(params, device):
    with pytest.raises(ValueError, match="^kp: expected 5 entries"):
        make_chain(params, device, n=2, kp=(100.0,) * 4)
    with pytest.raises(ValueError, match="^default_q: expected 5 .* or 10 .* entries, got 3"):
        make_chain(params, device, n=2, default_q=(0.0,) * 3)
    spec = ActuatorSpec.build(params, ChainUse())
    with pytest.raises(ValueError, match="^num_envs: expected >= 1"):
        WarpChain(spec, 0, device)
    with pytest.raises(ValueError, match="^dt: expected a chain step > 0 s"):
        WarpChain(spec, 2, device, dt=0.0)
    chain, _ = make_chain(params, device, n=2)
    with pytest.raises(ValueError, match=r"^K: tendon stiffness must be > 0"):
        chain.set_env_params(K=np.array([6.5e5, -1.0]))
    with pytest.raises(ValueError, match=r"^lam: expected finite values of shape \(2, 10\)"):
        chain.set_env_params(lam=np.zeros((2, 5)))
    with pytest.raises(ValueError, match=r"^lam: motor attenuation must be in \[0, 1\)"):
        chain.set_env_params(lam=np.ones((2, D)))
    with pytest.raises(ValueError, match=r"^eps: must be > 0"):
        chain.set_env_params(eps=np.array([0.05, 0.0]))
    with pytest.raises(ValueError, match=r"^strength: expected finite values"):
        chain.set_env_params(strength=np.full((2, D), np.nan))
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
    chain, use = make_chain(params, device, n=32, control_type="P")
    s = random_state(rng, 32)
    s["tau_prev"][:] = 0.0
    full = torch.zeros((32, D + 6), dtype=torch.float32)
    full[:, 6:] = torch.from_numpy(s["q"].astype(np.float32))
    joint_f = torch.zeros((32, D), dtype=torch.float32)
    t = lambda x: torch.from_numpy(x.astype(np.float32))
    chain.step(full[:, 6:], t(s["qd"]), t(s["actions"]), joint_f)
    want = reference(params, use, s)
    assert np.abs(want["tau_j"]).max() > 1.0
    assert_close32(joint_f.numpy(), want["tau_j"], rtol=1e-4, name="tau_j via torch")
