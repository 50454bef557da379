"""The per-leg Warp functions (``kernels/leg.py``) for leg sizes other than the biped's five joints: the
error-model and motor-box kernels generated for M = 1, 2, 3 against their NumPy references."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import assert_close32, to_wp

from legged_tendon.kernels import ErrorModel, Transmission, motor_torque_bound
from legged_tendon.kernels import error_model_ref as eref
from legged_tendon.kernels import torque_bound_ref as tref
from legged_tendon.kernels.leg import leg_funcs

LEGS = 2


def random_map(rng: np.random.Generator, M: int) -> np.ndarray:
    """An invertible coupling matrix with mixed signs and some zeros (joint torque = A motor torque)."""
    A = np.eye(M) * rng.uniform(0.8, 1.5, M)
    for i in range(M - 1):
        A[i, i + 1] = rng.uniform(-0.6, 0.6)
    return A


def stages(M: int) -> tuple[np.ndarray, np.ndarray]:
    """Direct, single and (from three joints on) a cascaded joint whose upstream is joint 1."""
    stage = np.array([0, 1, 2][:M] + [1] * max(0, M - 3))
    up = np.array([-1] * M)
    if M >= 3:
        up[2] = 1
    return stage, up


@pytest.mark.parametrize("M", [1, 2, 3])
def test_error_model_other_leg_sizes(device, M):
    rng = np.random.default_rng(10 + M)
    n, D = 7, LEGS * M
    A = random_map(rng, M)
    r_m = rng.uniform(0.01, 0.03, M)
    stage, up = stages(M)
    x = {"m_c": rng.uniform(-3, 3, (n, D)), "m_t": rng.uniform(-3, 3, (n, D)), "j_c": rng.uniform(-1, 1, (n, D)),
         "tau_m": rng.uniform(-60, 60, (n, D)), "lam": rng.uniform(0.05, 0.1, (n, D)), "K": rng.uniform(3e5, 1e6, n)}
    x = {k: v.astype(np.float32).astype(np.float64) for k, v in x.items()}
    model = ErrorModel(Transmission(A, LEGS, device), r_m, stage, up)
    got = {k: v.numpy() for k, v in model(*(to_wp(x[k], device) for k in ("m_c", "m_t", "j_c", "tau_m", "lam",
                                                                           "K"))).items()}
    want = eref.error_terms(x["m_c"], x["m_t"], x["j_c"], x["tau_m"], x["lam"], x["K"], r_m.astype(np.float32),
                            stage, up, A.astype(np.float32).astype(np.float64), LEGS)
    for k in ("e1", "e2", "dtau_e", "dtau"):
        assert_close32(got[k], want[k], rtol=1e-4, scale=np.abs(want[k]).max() + 1.0, name=f"M={M} {k}")
    if M >= 2:
        assert np.all(np.abs(want["dtau_e"][:, 1]) > 0)  # the tendon terms are exercised


@pytest.mark.parametrize("M", [1, 3])
@pytest.mark.parametrize("mapping", ["abs", "inscribed"])
def test_motor_box_other_leg_sizes(device, M, mapping):
    rng = np.random.default_rng(20 + M)
    n, D = 9, LEGS * M
    A = random_map(rng, M)
    peak = rng.uniform(40, 90, M)
    hi = rng.uniform(-20, 120, (n, D)).astype(np.float32).astype(np.float64)
    lo = (hi - rng.uniform(0, 150, (n, D))).astype(np.float32).astype(np.float64)
    tr = Transmission(A, LEGS, device)
    got_lo, got_hi = (a.numpy() for a in motor_torque_bound(to_wp(hi, device), tr, to_wp(np.tile(peak, LEGS), device),
                                                             mapping, b_j_lo=to_wp(lo, device)))
    want_lo, want_hi = tref.motor_torque_bound(hi, A.astype(np.float32).astype(np.float64), peak.astype(np.float32),
                                               mapping, LEGS, b_j_lo=lo)
    assert_close32(got_hi, want_hi, scale=300.0, name=f"M={M} {mapping} hi")
    assert_close32(got_lo, want_lo, scale=300.0, name=f"M={M} {mapping} lo")
    assert np.any(got_hi < np.tile(peak, LEGS))  # not every motor at its cap


def test_leg_funcs_are_cached_and_checked():
    assert leg_funcs(4) is leg_funcs(4)
    assert leg_funcs(4).vec is not leg_funcs(3).vec
    with pytest.raises(ValueError, match="joints per leg"):
        leg_funcs(0)
