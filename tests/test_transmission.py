"""Transmission kernels (motor <-> joint maps) against the NumPy reference, hand-derived values,
inverse and power-conservation properties, and input validation."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import warp as wp
from conftest import N_ENVS, NUM_LEGS, D, M, assert_close32, to_wp
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from legged_tendon.kernels import Transmission
from legged_tendon.kernels import transmission_ref as ref

# The paper's coupling matrix as printed (Sec. 2.4.1): expanding along the first row [1, 0, 0],
# det = 0.5 * 0.74 - 0.5 * 0.74 = 0 (a minus sign was lost in extraction).
PAPER_PRINTED_J = np.array([[1.0, 0.0, 0.0], [0.384, 0.5, 0.5], [0.0, 0.74, 0.74]])
COUPLED = [0, 3, 4]
MAPS = {  # method name -> (reference function, name of the input argument in error messages)
    "motor_to_joint_torque": (ref.motor_to_joint_torque, "tau_m"),
    "joint_to_motor_torque": (ref.joint_to_motor_torque, "tau_j"),
    "joint_to_motor_pos": (ref.joint_to_motor_pos, "q"),
    "motor_to_joint_pos": (ref.motor_to_joint_pos, "theta_m"),
}


def full_from_block(block: np.ndarray) -> np.ndarray:
    """5x5 identity with a 3x3 coupling block at (hip_pitch, knee, ankle)."""
    full = np.eye(M)
    full[np.ix_(COUPLED, COUPLED)] = block
    return full


@pytest.fixture(scope="module")
def A(params) -> np.ndarray:
    return params.torque_map()


@pytest.fixture(scope="module")
def tr(A, device) -> Transmission:
    return Transmission(A, NUM_LEGS, device)


# ---------------------------------------------------------------------------------------- vs reference
@pytest.mark.parametrize("method", sorted(MAPS))
def test_kernel_matches_reference_random_batch(tr, A, device, rng, method):
    x = rng.uniform(-50.0, 50.0, size=(N_ENVS, D))
    got = getattr(tr, method)(to_wp(x, device)).numpy()
    want = MAPS[method][0](x.astype(np.float32), A, NUM_LEGS)
    assert_close32(got, want, scale=50.0 * np.abs(np.linalg.inv(A)).sum(), name=method)


@pytest.mark.parametrize("method", sorted(MAPS))
def test_per_leg_matrices(device, rng, method):
    """An (L, M, M) stack: each leg uses its own matrix (here the right leg has a different coupling)."""
    left = np.diag([1.0, 1.0, 1.0, 3.0, 2.0]) @ full_from_block(np.array([[1, 0, 0], [0.384, 0.5, 0.5],
                                                                           [0, 0.74, -0.74]]))
    right = np.diag([1.0, 2.0, 1.0, 4.0, 2.5]) @ full_from_block(np.array([[1, 0, 0], [0.2, 0.6, 0.4],
                                                                            [0, 0.5, -0.9]]))
    stack = np.stack([left, right])
    t = Transmission(stack, NUM_LEGS, device)
    x = rng.normal(size=(N_ENVS, D))
    got = getattr(t, method)(to_wp(x, device)).numpy()
    want = MAPS[method][0](x.astype(np.float32), stack, NUM_LEGS)
    assert_close32(got, want, scale=20.0, name=method)
    # the legs really differ (so a kernel using leg 0's matrix for both legs would fail above)
    assert not np.allclose(want[:, M:], MAPS[method][0](x[:, M:], stack[0][None], 1))


def test_zero_maps_to_zero(tr, device):
    z = wp.zeros((3, D), dtype=float, device=device)
    for method in MAPS:
        assert np.all(getattr(tr, method)(z).numpy() == 0.0)


# ---------------------------------------------------------------------------------------- hand-derived
def test_uncoupled_positions_are_paper_ratios(device, rng):
    """A = diag(k): the motor angle is k q and the joint angle implied by a motor angle is m / k
    (paper: e_knee1 = m_kc/3 - j_kc, e_ankle1 = m_ac/2 - j_ac + ...)."""
    k = np.array([1.0, 1.0, 1.0, 3.0, 2.0])
    t = Transmission(np.diag(k), NUM_LEGS, device)
    q = rng.uniform(-1.0, 1.0, size=(N_ENVS, D))
    kk = np.tile(k, NUM_LEGS)
    np.testing.assert_allclose(t.joint_to_motor_pos(to_wp(q, device)).numpy(), kk * q, rtol=1e-6, atol=1e-6)
    m = rng.uniform(-3.0, 3.0, size=(N_ENVS, D))
    q_hat = t.motor_to_joint_pos(to_wp(m, device)).numpy()
    np.testing.assert_allclose(q_hat[:, 3], m[:, 3] / 3.0, rtol=1e-6, atol=1e-6)  # left knee: m_kc / 3
    np.testing.assert_allclose(q_hat[:, 9], m[:, 9] / 2.0, rtol=1e-6, atol=1e-6)  # right ankle: m_ac / 2
    tau_m = rng.uniform(-10, 10, size=(N_ENVS, D))
    np.testing.assert_allclose(t.motor_to_joint_torque(to_wp(tau_m, device)).numpy(), kk * tau_m, rtol=1e-6,
                               atol=1e-5)


def test_coupled_torque_map_by_hand(tr, device):
    """tau_j = diag(k) J_full tau_m with the committed J block, written out for one motor torque vector."""
    tau_m = np.array([[2.0, 0.5, -1.0, 4.0, 1.0] * NUM_LEGS])
    # hip pitch: 1*2; roll, yaw direct; knee: 3*(0.384*2 + 0.5*4 + 0.5*1); ankle: 2*(0.74*4 - 0.74*1)
    want = np.array([2.0, 0.5, -1.0, 3.0 * (0.768 + 2.0 + 0.5), 2.0 * (2.96 - 0.74)] * NUM_LEGS)
    got = tr.motor_to_joint_torque(to_wp(tau_m, device)).numpy()[0]
    np.testing.assert_allclose(got, want, rtol=1e-6)


# ---------------------------------------------------------------------------------------- properties
def test_inverse_maps_compose_to_identity(tr, A, device, rng):
    """J . J^-1 = I on the device matrices and through the kernels (torques and positions)."""
    for leg in range(NUM_LEGS):
        np.testing.assert_allclose(tr.A.numpy()[leg] @ tr.A_inv.numpy()[leg], np.eye(M), atol=1e-6)
        np.testing.assert_allclose(tr.A_T.numpy()[leg] @ tr.A_invT.numpy()[leg], np.eye(M), atol=1e-6)
    np.testing.assert_allclose(A @ np.linalg.inv(A), np.eye(M), atol=1e-12)
    x = to_wp(rng.uniform(-30.0, 30.0, size=(N_ENVS, D)), device)
    back = tr.motor_to_joint_torque(tr.joint_to_motor_torque(x)).numpy()
    np.testing.assert_allclose(back, x.numpy(), atol=1e-4)
    back = tr.motor_to_joint_pos(tr.joint_to_motor_pos(x)).numpy()
    np.testing.assert_allclose(back, x.numpy(), atol=1e-4)


def test_power_is_conserved(tr, A, device, rng):
    """With positions mapped by the conjugate (theta_dot_m = A^T q_dot), tau_m . theta_dot_m = tau_j . q_dot."""
    tau_m = rng.uniform(-40.0, 40.0, size=(N_ENVS, D))
    qd = rng.uniform(-20.0, 20.0, size=(N_ENVS, D))
    # reference, float64: exact up to rounding
    p_m = np.sum(tau_m * ref.joint_to_motor_pos(qd, A, NUM_LEGS), axis=1)
    p_j = np.sum(ref.motor_to_joint_torque(tau_m, A, NUM_LEGS) * qd, axis=1)
    np.testing.assert_allclose(p_m, p_j, rtol=1e-10, atol=1e-8)
    # kernels, float32
    th_m = tr.joint_to_motor_vel(to_wp(qd, device)).numpy()
    tau_j = tr.motor_to_joint_torque(to_wp(tau_m, device)).numpy()
    scale = np.sum(np.abs(tau_m) * np.abs(th_m), axis=1)
    assert np.all(np.abs(np.sum(tau_m * th_m, axis=1) - np.sum(tau_j * qd, axis=1)) <= 1e-5 * scale + 1e-3)


@settings(max_examples=25, deadline=None)
@given(x=arrays(np.float64, (4, D), elements=st.floats(-1e3, 1e3, allow_nan=False)))
def test_roundtrip_property(tr, device, x):
    """Any finite input round-trips through A^-1 then A (float32 relative accuracy)."""
    back = tr.motor_to_joint_torque(tr.joint_to_motor_torque(to_wp(x, device))).numpy()
    assert np.all(np.abs(back - x) <= 1e-5 * (np.abs(x).max() + 1.0))


# ---------------------------------------------------------------------------------------- rejection
def test_singular_paper_matrix_rejected(device):
    A_bad = np.diag([1.0, 1.0, 1.0, 3.0, 2.0]) @ full_from_block(PAPER_PRINTED_J)
    with pytest.raises(ValueError, match="singular"):
        Transmission(A_bad, NUM_LEGS, device)
    with pytest.raises(ValueError, match="singular"):
        ref.check_invertible(A_bad)


def test_ill_conditioned_and_malformed_rejected(device):
    nearly = np.eye(M)
    nearly[4, 4] = 1e-8
    with pytest.raises(ValueError, match="condition number"):
        Transmission(nearly, NUM_LEGS, device)
    with pytest.raises(ValueError, match="square"):
        ref.check_invertible(np.ones((3, 4)))
    bad = np.eye(M)
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        ref.check_invertible(bad)


# ---------------------------------------------------------------------------------------- inputs
def test_torch_float32_zero_copy(tr, A, rng):
    x = torch.from_numpy(rng.normal(size=(N_ENVS, D)).astype(np.float32))
    out = torch.zeros((N_ENVS, D), dtype=torch.float32)
    res = tr.motor_to_joint_torque(x, out=out)
    want = ref.motor_to_joint_torque(x.numpy(), A, NUM_LEGS)
    assert_close32(out.numpy(), want, scale=10.0, name="torch out")  # written through the shared memory
    assert res.ptr == out.data_ptr()


@pytest.mark.parametrize("method", sorted(MAPS))
def test_torch_float64_rejected(tr, method):
    x = torch.zeros((4, D), dtype=torch.float64)
    with pytest.raises(ValueError, match=f"^{MAPS[method][1]}: expected torch dtype torch.float32"):
        getattr(tr, method)(x)


@pytest.mark.parametrize("method", sorted(MAPS))
def test_wrong_shape_names_argument(tr, device, method):
    name = MAPS[method][1]
    with pytest.raises(ValueError, match=rf"^{name}: expected shape \(\*, {D}\), got \(4, {D - 1}\)"):
        getattr(tr, method)(wp.zeros((4, D - 1), dtype=float, device=device))
    with pytest.raises(ValueError, match=f"^{name}: expected shape"):
        getattr(tr, method)(wp.zeros(D, dtype=float, device=device))


def test_wrong_dtype_type_and_out_rejected(tr, device):
    with pytest.raises(ValueError, match="^tau_m: expected dtype float32"):
        tr.motor_to_joint_torque(wp.zeros((4, D), dtype=wp.float64, device=device))
    with pytest.raises(ValueError, match="^tau_m: expected a wp.array or torch.Tensor, got ndarray"):
        tr.motor_to_joint_torque(np.zeros((4, D), dtype=np.float32))
    with pytest.raises(ValueError, match=r"^out: expected shape \(4, 10\), got \(5, 10\)"):
        tr.motor_to_joint_torque(wp.zeros((4, D), dtype=float, device=device),
                                 out=wp.zeros((5, D), dtype=float, device=device))
    with pytest.raises(ValueError) as info:
        tr.motor_to_joint_torque(wp.zeros((4, D - 1), dtype=float, device=device))
    assert "\n" not in str(info.value)
