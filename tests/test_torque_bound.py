"""Torque-bound kernels: joint bound (4 modes), motor-space box mapping, clip + soft-limit penalty and
bound metrics, against the NumPy reference, hand-computed numbers and physical properties."""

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

from legged_tendon.kernels import Transmission, bound_metrics, clip_and_penalty, joint_torque_bound, motor_torque_bound
from legged_tendon.kernels import torque_bound_ref as ref

MODES = ("paper", "power_conserving", "dc_motor", "static")
KNEE = 3


@pytest.fixture(scope="module")
def joint_args(params, device) -> dict[str, np.ndarray]:
    """Per-joint parameters tiled over both legs, (D,) each."""
    t = lambda x: np.tile(np.asarray(x, dtype=np.float64), NUM_LEGS)
    return {"k": t(params.k), "p_limit": t(params.power_limit), "peak": t(params.peak_torque),
            "w_max": t(params.max_speed)}


def kernel_bound(joint_args, device, qd, dtau, eps, mode, delta_sign="abs") -> np.ndarray:
    ja = {k: to_wp(v, device) for k, v in joint_args.items()}
    return joint_torque_bound(to_wp(qd, device), to_wp(dtau, device), ja["k"], ja["p_limit"], ja["peak"],
                              ja["w_max"], to_wp(eps, device), mode=mode, delta_sign=delta_sign).numpy()


def ref_bound(joint_args, qd, dtau, eps, mode, delta_sign="abs") -> np.ndarray:
    f = lambda a: np.asarray(a, dtype=np.float32).astype(np.float64)
    return ref.joint_torque_bound(f(qd), f(dtau), joint_args["k"], joint_args["p_limit"], joint_args["peak"],
                                  joint_args["w_max"], f(eps), mode, delta_sign)


def one_joint(joint: int, qd: float, dtau: float) -> tuple[np.ndarray, np.ndarray]:
    qdv, dv = np.zeros((1, D)), np.zeros((1, D))
    qdv[0, joint], dv[0, joint] = qd, dtau
    return qdv, dv


# ---------------------------------------------------------------------------------------- joint bound
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("delta_sign", ["abs", "signed"])
def test_joint_bound_matches_reference(joint_args, device, rng, mode, delta_sign):
    qd = rng.uniform(-40.0, 40.0, size=(N_ENVS, D))  # both signs, beyond the motors' no-load speed
    qd[:8] = 0.0  # qdot = 0 rows
    dtau = rng.uniform(-30.0, 30.0, size=(N_ENVS, D))
    eps = rng.uniform(0.01, 0.1, size=N_ENVS)
    got = kernel_bound(joint_args, device, qd, dtau, eps, mode, delta_sign)
    want = ref_bound(joint_args, qd, dtau, eps, mode, delta_sign)
    assert_close32(got, want, scale=float(np.max(joint_args["k"] * joint_args["peak"])), name=mode)
    assert np.all(np.isfinite(got))


@pytest.mark.parametrize("qd, dtau, expected", [
    # knee: k = 3, P = 450 W, motor peak 60 N*m (cap k*peak = 180 N*m), w_max = 30 rad/s, eps = 0.05 rad/s
    (25.0, 2.0, {"paper": 450 * 9 / 25.05 - 6, "power_conserving": 450 / 25.05 - 6, "dc_motor": 0.0,
                 "static": 180.0}),
    (5.0, 2.0, {"paper": 180.0 - 6, "power_conserving": 450 / 5.05 - 6, "dc_motor": 180 * 0.5 - 6,
                "static": 180.0}),
    (-5.0, -2.0, {"paper": 180.0 - 6, "power_conserving": 450 / 5.05 - 6, "dc_motor": 180 * 0.5 - 6,
                  "static": 180.0}),
    (0.0, 0.0, {"paper": 180.0, "power_conserving": 180.0, "dc_motor": 180.0, "static": 180.0}),
])
@pytest.mark.parametrize("mode", MODES)
def test_joint_bound_hand_computed(joint_args, device, qd, dtau, expected, mode):
    qdv, dv = one_joint(KNEE, qd, dtau)
    eps = np.array([0.05])
    want = expected[mode]
    np.testing.assert_allclose(ref_bound(joint_args, qdv, dv, eps, mode)[0, KNEE], want, rtol=1e-6)
    np.testing.assert_allclose(kernel_bound(joint_args, device, qdv, dv, eps, mode)[0, KNEE], want, rtol=1e-5)


def test_delta_sign_signed_raises_bound_for_negative_error(joint_args, device):
    qdv, dv = one_joint(KNEE, 25.0, -2.0)
    eps = np.array([0.05])
    signed = kernel_bound(joint_args, device, qdv, dv, eps, "paper", "signed")[0, KNEE]
    absol = kernel_bound(joint_args, device, qdv, dv, eps, "paper", "abs")[0, KNEE]
    np.testing.assert_allclose(signed, 450 * 9 / 25.05 + 6, rtol=1e-5)
    np.testing.assert_allclose(absol, 450 * 9 / 25.05 - 6, rtol=1e-5)


@pytest.mark.parametrize("mode", ["paper", "power_conserving", "dc_motor"])
def test_bound_saturates_at_zero(joint_args, device, mode):
    """A torque error larger than the capacity gives a zero (never negative) bound."""
    qdv, dv = one_joint(KNEE, 10.0, 500.0)
    got = kernel_bound(joint_args, device, qdv, dv, np.array([0.05]), mode)
    assert got[0, KNEE] == 0.0


@settings(max_examples=20, deadline=None)
@given(qd=arrays(np.float64, (64, D), elements=st.floats(-60.0, 60.0, allow_nan=False)),
       dtau=st.floats(0.0, 50.0))
def test_bound_properties(joint_args, device, qd, dtau):
    """0 <= bound <= k peak; even in qd; non-increasing in |qd| (velocity modes) and in |dtau|."""
    eps = np.full(64, 0.05)
    cap = joint_args["k"] * joint_args["peak"]
    order = np.argsort(np.abs(qd), axis=0)
    for mode in MODES:
        b = kernel_bound(joint_args, device, qd, np.full_like(qd, dtau), eps, mode)
        assert np.all(b >= 0.0) and np.all(b <= cap * (1 + 1e-6))
        np.testing.assert_allclose(kernel_bound(joint_args, device, -qd, np.full_like(qd, -dtau), eps, mode), b)
        sorted_b = np.take_along_axis(b, order, axis=0)
        assert np.all(np.diff(sorted_b, axis=0) <= 1e-4 * cap)
        more_err = kernel_bound(joint_args, device, qd, np.full_like(qd, dtau + 1.0), eps, mode)
        assert np.all(more_err <= b + 1e-4)


def test_power_conserving_mode_conserves_power(joint_args, device):
    """At the power_conserving bound the joint power |tau_j qd| never exceeds P_limit, and (uncoupled
    joint, theta_dot_m = k qd, tau_m = tau_j / k) the motor power equals it. The paper's k^2 bound
    lets the knee (k = 3) deliver ~k^2 = 9 times the motor's power limit."""
    qd = np.tile(np.linspace(0.0, 40.0, 401)[:, None], (1, D))
    eps = np.full(qd.shape[0], 0.05)
    k, P = joint_args["k"], joint_args["p_limit"]
    b = kernel_bound(joint_args, device, qd, np.zeros_like(qd), eps, "power_conserving")
    joint_power = b * qd
    motor_power = (b / k) * (k * qd)
    assert np.all(joint_power <= P * (1 + 1e-6))
    np.testing.assert_allclose(motor_power, joint_power, rtol=1e-6)
    assert np.all(joint_power[-1] > 0.95 * P)  # power-limited, not peak-limited, at high speed
    paper = kernel_bound(joint_args, device, qd, np.zeros_like(qd), eps, "paper")
    assert (paper[:, KNEE] * qd[:, KNEE]).max() > 8.9 * P[KNEE]


def test_joint_bound_rejects_bad_arguments(joint_args, device):
    ja = {k: to_wp(v, device) for k, v in joint_args.items()}
    qd, dt, eps = (wp.zeros((4, D), dtype=float, device=device), wp.zeros((4, D), dtype=float, device=device),
                   wp.zeros(4, dtype=float, device=device))
    args = [ja["k"], ja["p_limit"], ja["peak"], ja["w_max"]]
    with pytest.raises(ValueError, match="^mode: expected one of"):
        joint_torque_bound(qd, dt, *args, eps, mode="fast")
    with pytest.raises(ValueError, match="^delta_sign: expected 'abs' or 'signed'"):
        joint_torque_bound(qd, dt, *args, eps, delta_sign="neg")
    with pytest.raises(ValueError, match=r"^dtau: expected shape \(4, 10\)"):
        joint_torque_bound(qd, wp.zeros((4, 9), dtype=float, device=device), *args, eps)
    with pytest.raises(ValueError, match=r"^k: expected shape \(10,\)"):
        joint_torque_bound(qd, dt, wp.zeros(5, dtype=float, device=device), *args[1:], eps)
    with pytest.raises(ValueError, match=r"^eps: expected shape \(4,\)"):
        joint_torque_bound(qd, dt, *args, wp.zeros(5, dtype=float, device=device))
    with pytest.raises(ValueError, match="^qd: expected torch dtype torch.float32"):
        joint_torque_bound(torch.zeros((4, D), dtype=torch.float64), dt, *args, eps)


def test_joint_bound_torch_float32(joint_args, device, rng):
    qd = rng.uniform(-20, 20, size=(32, D))
    dtau = rng.uniform(-5, 5, size=(32, D))
    t = lambda x: torch.from_numpy(np.asarray(x, dtype=np.float32))
    out = torch.zeros((32, D), dtype=torch.float32)
    joint_torque_bound(t(qd), t(dtau), *(t(joint_args[k]) for k in ("k", "p_limit", "peak", "w_max")),
                       t(np.full(32, 0.05)), mode="paper", out=out)
    assert_close32(out.numpy(), ref_bound(joint_args, qd, dtau, np.full(32, 0.05), "paper"), scale=300.0)


# ---------------------------------------------------------------------------------------- motor bound
@pytest.fixture(scope="module")
def tr(params, device) -> Transmission:
    return Transmission(params.torque_map(), NUM_LEGS, device)


@pytest.mark.parametrize("mapping", ["abs", "inscribed"])
def test_motor_bound_matches_reference(params, tr, device, rng, mapping):
    b_j = rng.uniform(0.0, 300.0, size=(N_ENVS, D))
    b_j[:4] = 0.0  # a fully saturated joint bound maps to a zero motor bound
    got = motor_torque_bound(to_wp(b_j, device), tr, to_wp(np.tile(params.peak_torque, NUM_LEGS), device),
                             mapping=mapping).numpy()
    want = ref.motor_torque_bound(b_j.astype(np.float32), params.torque_map(), params.peak_torque, mapping,
                                  NUM_LEGS)
    assert_close32(got, want, scale=300.0 * np.abs(np.linalg.inv(params.torque_map())).sum(), name=mapping)
    assert np.all(got[:4] == 0.0)
    assert np.any(got < np.tile(params.peak_torque, NUM_LEGS))  # the peak cap does not hide the mapping


def test_motor_bound_hand_computed(params, tr, device):
    """Inscribed mapping written out for the committed A: rows 3 = [1.152, 0, 0, 1.5, 1.5] (|.| sum 4.152)
    and 4 = [0, 0, 0, 1.48, -1.48] (sum 2.96); uncoupled mapping: b_m = b_j / k."""
    b_j = np.array([[100.0, 40.0, 30.0, 120.0, 50.0] * NUM_LEGS])
    big = to_wp(np.full(D, 1e4), device)
    got = motor_torque_bound(to_wp(b_j, device), tr, big, mapping="inscribed").numpy()[0, :M]
    want = [min(100.0, 120.0 / 4.152), 40.0, 30.0, min(120.0 / 4.152, 50.0 / 2.96), min(120.0 / 4.152, 50.0 / 2.96)]
    np.testing.assert_allclose(got, want, rtol=1e-5)
    diag = Transmission(np.diag(params.k), NUM_LEGS, device)
    for mapping in ("abs", "inscribed"):
        got = motor_torque_bound(to_wp(b_j, device), diag, big, mapping=mapping).numpy()[0]
        np.testing.assert_allclose(got, b_j[0] / np.tile(params.k, NUM_LEGS), rtol=1e-6)
    capped = motor_torque_bound(to_wp(b_j, device), diag, to_wp(np.full(D, 35.0), device), mapping="abs").numpy()[0]
    np.testing.assert_allclose(capped, np.minimum(b_j[0] / np.tile(params.k, NUM_LEGS), 35.0), rtol=1e-6)


def vertices(b: np.ndarray) -> np.ndarray:
    """All 2^M sign combinations of a box half-width vector (M,) -> (2^M, M)."""
    return np.array(list(itertools.product((-1.0, 1.0), repeat=b.shape[0]))) * b


def test_box_mappings_geometry(params, tr, device, rng):
    """abs: the motor box contains A^-1 of the whole joint box (and touches it: bounding box), but its
    corners can map outside the joint box. inscribed: A maps the whole motor box inside the joint box."""
    A = params.torque_map()
    A_inv = np.linalg.inv(A)
    b_j = rng.uniform(10.0, 200.0, size=(64, D))
    big = to_wp(np.full(D, 1e6), device)
    b_abs = motor_torque_bound(to_wp(b_j, device), tr, big, mapping="abs").numpy().astype(np.float64)
    b_ins = motor_torque_bound(to_wp(b_j, device), tr, big, mapping="inscribed").numpy().astype(np.float64)
    exceeded = False
    for e in range(64):
        for leg in range(NUM_LEGS):
            s = slice(leg * M, leg * M + M)
            pre = vertices(b_j[e, s]) @ A_inv.T  # A^-1 applied to every joint-box corner
            assert np.all(np.abs(pre) <= b_abs[e, s] * (1 + 1e-5))
            np.testing.assert_allclose(np.abs(pre).max(axis=0), b_abs[e, s], rtol=1e-5)
            img = vertices(b_ins[e, s]) @ A.T
            assert np.all(np.abs(img) <= b_j[e, s] * (1 + 1e-5))
            exceeded |= bool(np.any(np.abs(vertices(b_abs[e, s]) @ A.T) > b_j[e, s] * 1.01))
    assert exceeded, "abs mapping should allow joint torques over tau_j,safe at some motor-box corner"


def test_motor_bound_rejects_bad_arguments(params, tr, device):
    pk = to_wp(np.tile(params.peak_torque, NUM_LEGS), device)
    with pytest.raises(ValueError, match="^mapping: expected one of"):
        motor_torque_bound(wp.zeros((2, D), dtype=float, device=device), tr, pk, mapping="box")
    with pytest.raises(ValueError, match=r"^b_j: expected shape \(\*, 10\)"):
        motor_torque_bound(wp.zeros((2, 5), dtype=float, device=device), tr, pk)
    with pytest.raises(ValueError, match=r"^peak_m: expected shape \(10,\)"):
        motor_torque_bound(wp.zeros((2, D), dtype=float, device=device), tr, to_wp(params.peak_torque, device))


# ---------------------------------------------------------------------------------------- clip + penalty
def test_clip_and_penalty_matches_reference(device, rng):
    tau = rng.uniform(-200.0, 200.0, size=(N_ENVS, D))
    bound = rng.uniform(0.0, 150.0, size=(N_ENVS, D))
    tau[0], bound[0] = 0.0, 0.0  # zero bound, zero command
    c, p = clip_and_penalty(to_wp(tau, device), to_wp(bound, device), soft=0.95)
    t32, b32 = tau.astype(np.float32).astype(np.float64), bound.astype(np.float32).astype(np.float64)
    np.testing.assert_allclose(c.numpy(), ref.clip_torque(t32, b32), rtol=1e-7)
    assert_close32(p.numpy(), ref.soft_limit_penalty(t32, b32, 0.95), scale=D * 200.0, name="penalty")


def test_clip_and_penalty_hand_computed(device):
    tau = np.array([[10.0, -30.0] + [0.0] * 8])
    bound = np.array([[20.0, 20.0] + [1.0] * 8])
    c, p = clip_and_penalty(to_wp(tau, device), to_wp(bound, device), soft=0.95)
    np.testing.assert_allclose(c.numpy()[0, :2], [10.0, -20.0])
    np.testing.assert_allclose(p.numpy()[0], 30.0 - 19.0, rtol=1e-6)  # |10| < 19 costs nothing


@settings(max_examples=25, deadline=None)
@given(tau=arrays(np.float64, (16, D), elements=st.floats(-1e3, 1e3, allow_nan=False)),
       bound=arrays(np.float64, (16, D), elements=st.floats(0.0, 500.0, allow_nan=False)),
       soft=st.floats(0.5, 1.0))
def test_clip_never_exceeds_bound(device, tau, bound, soft):
    c, _ = clip_and_penalty(to_wp(tau, device), to_wp(bound, device), soft=soft)
    assert np.all(np.abs(c.numpy()) <= bound.astype(np.float32))


def test_penalty_zero_inside_linear_outside(device):
    """One joint swept across the soft limit: 0 for |tau| <= soft b, slope 1 (per N*m) beyond it."""
    b, soft = 40.0, 0.95
    sweep = np.linspace(-120.0, 120.0, 241)
    tau = np.zeros((sweep.size, D))
    tau[:, 4] = sweep
    bound = np.full_like(tau, b)
    _, p = clip_and_penalty(to_wp(tau, device), to_wp(bound, device), soft=soft)
    p = p.numpy()
    inside = np.abs(sweep) <= soft * b
    assert np.all(p[inside] == 0.0)
    np.testing.assert_allclose(p[~inside], np.abs(sweep[~inside]) - soft * b, rtol=1e-5, atol=1e-4)
    assert p[-1] > 0 and p[0] > 0  # evaluated on the unclipped command: grows beyond the clip bound


def test_clip_and_penalty_rejects_bad_arguments(device):
    z = wp.zeros((2, D), dtype=float, device=device)
    with pytest.raises(ValueError, match=r"^soft: must be in \(0, 1\]"):
        clip_and_penalty(z, z, soft=1.5)
    with pytest.raises(ValueError, match=r"^bound: expected shape \(2, 10\)"):
        clip_and_penalty(z, wp.zeros((2, 9), dtype=float, device=device))
    with pytest.raises(ValueError, match=r"^penalty: expected shape \(2,\)"):
        clip_and_penalty(z, z, penalty=wp.zeros(3, dtype=float, device=device))


# ---------------------------------------------------------------------------------------- metrics
def test_bound_metrics(device, rng):
    tau_j = rng.uniform(-100, 100, size=(N_ENVS, D))
    qd = rng.uniform(-20, 20, size=(N_ENVS, D))
    safe = rng.uniform(0, 100, size=(N_ENVS, D))
    over, power = bound_metrics(to_wp(tau_j, device), to_wp(qd, device), to_wp(safe, device))
    f = lambda a: a.astype(np.float32).astype(np.float64)
    want_over, want_power = ref.bound_metrics(f(tau_j), f(qd), f(safe))
    np.testing.assert_array_equal(over.numpy(), want_over.astype(np.float32))
    assert_close32(power.numpy(), want_power, scale=2000.0, name="power")
    o, pw = bound_metrics(to_wp(np.array([[5.0, -5.0, 4.0] + [0.0] * 7]), device),
                          to_wp(np.array([[2.0, 3.0, 1.0] + [0.0] * 7]), device),
                          to_wp(np.array([[4.0, 4.0, 4.0] + [1.0] * 7]), device))
    np.testing.assert_array_equal(o.numpy()[0, :3], [1.0, 1.0, 0.0])  # |tau| = safe is not over
    np.testing.assert_allclose(pw.numpy()[0, :3], [10.0, -15.0, 4.0])
    with pytest.raises(ValueError, match=r"^tau_j_safe: expected shape \(2, 10\)"):
        bound_metrics(wp.zeros((2, D), dtype=float, device=device), wp.zeros((2, D), dtype=float, device=device),
                      wp.zeros((2, 3), dtype=float, device=device))
