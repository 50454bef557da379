"""Error-model kernel (e1, e2, dtau_e, dtau) against the NumPy reference and the paper's formulas
(Sec. 2.2.2-2.3, eqs. 9-14 and 22-27) written out by hand."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import warp as wp
from conftest import N_ENVS, NUM_LEGS, D, M, assert_close32, to_wp

from legged_tendon.kernels import ErrorModel, Transmission
from legged_tendon.kernels import error_model_ref as ref

KEYS = ("e1", "e2", "dtau_e", "dtau")
KNEE, ANKLE = 3, 4


def make_model(A: np.ndarray, params, device: str) -> ErrorModel:
    return ErrorModel(Transmission(A, NUM_LEGS, device), params.r_m, params.tendon_stage, params.upstream)


def random_inputs(rng: np.random.Generator, n: int = N_ENVS) -> dict[str, np.ndarray]:
    return {
        "m_c": rng.uniform(-3.0, 3.0, size=(n, D)),
        "m_t": rng.uniform(-3.0, 3.0, size=(n, D)),
        "j_c": rng.uniform(-1.0, 1.0, size=(n, D)),
        "tau_m": rng.uniform(-60.0, 60.0, size=(n, D)),
        "lam": rng.uniform(0.05, 0.1, size=(n, D)),
        "K": rng.uniform(3e5, 1e6, size=n),
    }


def run_kernel(model: ErrorModel, x: dict[str, np.ndarray], device: str) -> dict[str, np.ndarray]:
    res = model(*(to_wp(x[k], device) for k in ("m_c", "m_t", "j_c", "tau_m", "lam", "K")))
    return {k: v.numpy() for k, v in res.items()}


def run_ref(A: np.ndarray, params, x: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    f = {k: v.astype(np.float32).astype(np.float64) for k, v in x.items()}  # the kernel's float32 inputs
    return ref.error_terms(f["m_c"], f["m_t"], f["j_c"], f["tau_m"], f["lam"], f["K"], params.r_m,
                           params.tendon_stage, params.upstream, A, NUM_LEGS)


# ---------------------------------------------------------------------------------------- vs reference
def test_kernel_matches_reference_coupled(params, device, rng):
    A = params.torque_map()
    x = random_inputs(rng)
    got, want = run_kernel(make_model(A, params, device), x, device), run_ref(A, params, x)
    for key in KEYS:
        assert_close32(got[key], want[key], rtol=5e-5, name=key)
    # the batch exercises the tendon terms (not only zeros)
    assert np.all(np.abs(want["dtau_e"][:, [KNEE, ANKLE]]) > 0)


def test_kernel_matches_reference_rigid_tendon(params, device, rng):
    """A rigid tendon (motor angles = A^T q) leaves only the motor term: e1 = dtau_e = 0."""
    A = params.torque_map()
    x = random_inputs(rng)
    x["m_c"] = x["j_c"] @ np.kron(np.eye(NUM_LEGS), A)  # row-vector form of theta_m = A^T q per leg
    got = run_kernel(make_model(A, params, device), x, device)
    want = run_ref(A, params, x)
    np.testing.assert_allclose(want["e1"], 0.0, atol=5e-7)  # float32 rounding of m_c only
    np.testing.assert_allclose(got["e1"], 0.0, atol=2e-6)
    np.testing.assert_allclose(got["dtau_e"], 0.0, atol=2e-6 * 6.5e5 * 0.015**2 * 2)
    assert_close32(got["dtau"], x["lam"] * x["tau_m"], rtol=5e-5, name="dtau = lam tau_m")


# ---------------------------------------------------------------------------------------- hand-derived
def paper_formulas(x: dict[str, np.ndarray], r_knee: float, r_ankle: float) -> dict[str, np.ndarray]:
    """Paper Sec. 2.2.2-2.3 for an uncoupled transmission (knee 3:1, ankle 2:1), per leg."""
    n = x["j_c"].shape[0]
    out = {k: np.zeros((n, D)) for k in KEYS}
    k = np.array([1.0, 1.0, 1.0, 3.0, 2.0])
    for leg in range(NUM_LEGS):
        kn, an = leg * M + KNEE, leg * M + ANKLE
        mc, mt, jc, K = x["m_c"], x["m_t"], x["j_c"], x["K"]
        e_knee1 = mc[:, kn] / 3.0 - jc[:, kn]
        e_ankle1 = mc[:, an] / 2.0 - jc[:, an] + e_knee1
        out["e1"][:, kn], out["e1"][:, an] = e_knee1, e_ankle1
        out["dtau_e"][:, kn] = K * e_knee1 * r_knee**2
        out["dtau_e"][:, an] = K * (e_knee1 * r_knee**2 + e_ankle1 * r_ankle**2)
        for i in range(M):
            c = leg * M + i
            out["e2"][:, c] = (mt[:, c] - mc[:, c]) / k[i]
    out["dtau"] = out["dtau_e"] + x["lam"] * x["tau_m"]
    return out


def test_reference_and_kernel_match_paper_formulas_uncoupled(params, device, rng):
    A = np.diag(params.k)  # J = I: the paper's scalar per-joint relations
    x = random_inputs(rng)
    want = paper_formulas(x, params.pulleys["r_m_knee"], params.pulleys["r_m_ankle"])
    got_ref = run_ref(A, params, x)
    got = run_kernel(make_model(A, params, device), x, device)
    for key in KEYS:
        np.testing.assert_allclose(got_ref[key], want[key], rtol=1e-5, atol=1e-5, err_msg=key)
        assert_close32(got[key], want[key], rtol=5e-5, name=key)


def test_hand_computed_numbers(params, device):
    """One env, numbers worked out by hand: K r^2 = 6.5e5 N/m * (0.015 m)^2 = 146.25 N*m/rad."""
    x = {k: np.zeros((1, D)) for k in ("m_c", "m_t", "j_c", "tau_m", "lam")}
    x["K"] = np.array([6.5e5])
    x["m_c"][0, KNEE], x["j_c"][0, KNEE] = 0.303, 0.100  # e_knee1 = 0.101 - 0.100 = 0.001 rad
    x["m_c"][0, ANKLE], x["j_c"][0, ANKLE] = 0.204, 0.100  # e_ankle1 = 0.102 - 0.100 + 0.001 = 0.003 rad
    x["m_t"][0, KNEE] = 0.333  # e_knee2 = (0.333 - 0.303) / 3 = 0.01 rad
    x["tau_m"][0, KNEE], x["tau_m"][0, ANKLE] = 20.0, -10.0
    x["lam"][0, KNEE], x["lam"][0, ANKLE] = 0.075, 0.075
    got = run_kernel(make_model(np.diag(params.k), params, device), x, device)
    np.testing.assert_allclose(got["e1"][0, [KNEE, ANKLE]], [0.001, 0.003], atol=1e-7)
    np.testing.assert_allclose(got["e2"][0, KNEE], 0.01, atol=1e-7)
    np.testing.assert_allclose(got["dtau_e"][0, [KNEE, ANKLE]], [0.14625, 0.585], rtol=2e-4)
    np.testing.assert_allclose(got["dtau"][0, [KNEE, ANKLE]], [0.14625 + 1.5, 0.585 - 0.75], rtol=2e-4)
    assert np.all(got["dtau"][0, :3] == 0.0) and np.all(got["dtau"][0, M:] == 0.0)


def test_coupled_stretch_is_recovered(params, device, rng):
    """With motor angles A^T (q + delta) the implied joint angle is q + delta for any invertible A, so
    e_knee1 = delta_knee and e_ankle1 = delta_ankle + delta_knee (cascade) with the coupled matrix."""
    A = params.torque_map()
    x = random_inputs(rng)
    delta = rng.uniform(-0.02, 0.02, size=(N_ENVS, D))
    x["m_c"] = (x["j_c"] + delta) @ np.kron(np.eye(NUM_LEGS), A)
    got = run_kernel(make_model(A, params, device), x, device)
    for leg in range(NUM_LEGS):
        kn, an = leg * M + KNEE, leg * M + ANKLE
        np.testing.assert_allclose(got["e1"][:, kn], delta[:, kn], atol=5e-6)
        np.testing.assert_allclose(got["e1"][:, an], delta[:, an] + delta[:, kn], atol=5e-6)
        np.testing.assert_allclose(got["e1"][:, leg * M:leg * M + 3], 0.0)  # direct-drive hips


# ---------------------------------------------------------------------------------------- edge cases
@pytest.mark.parametrize("lam", [0.05, 0.1])
def test_lambda_at_its_bounds(params, device, rng, lam):
    A = params.torque_map()
    x = random_inputs(rng, 16)
    x["lam"] = np.full((16, D), lam)
    x["m_c"] = x["j_c"] @ np.kron(np.eye(NUM_LEGS), A)  # rigid: dtau = dtau_m only
    got = run_kernel(make_model(A, params, device), x, device)
    np.testing.assert_allclose(got["dtau"], lam * x["tau_m"], rtol=1e-5, atol=2e-4)


def test_sign_changes(params, device):
    """A negative stretch gives a negative elastic error; flipping every input flips every output."""
    A = np.diag(params.k)
    x = {k: np.zeros((2, D)) for k in ("m_c", "m_t", "j_c", "tau_m", "lam")}
    x["K"] = np.full(2, 6.5e5)
    x["m_c"][0, KNEE], x["m_t"][0, KNEE], x["tau_m"][0, KNEE], x["lam"][:, KNEE] = -0.03, 0.06, -5.0, 0.05
    for key in ("m_c", "m_t", "tau_m"):
        x[key][1] = -x[key][0]
    got = run_kernel(make_model(A, params, device), x, device)
    assert got["e1"][0, KNEE] < 0 and got["dtau_e"][0, KNEE] < 0 and got["dtau"][0, KNEE] < 0
    for key in KEYS:
        np.testing.assert_allclose(got[key][1], -got[key][0], atol=1e-7)


# ---------------------------------------------------------------------------------------- inputs
def test_torch_inputs_and_preallocated_outputs(params, device, rng):
    A = params.torque_map()
    model = make_model(A, params, device)
    x = random_inputs(rng, 64)
    t = {k: torch.from_numpy(v.astype(np.float32)) for k, v in x.items()}
    out = {k: torch.zeros((64, D), dtype=torch.float32) for k in KEYS}
    res = model(t["m_c"], t["m_t"], t["j_c"], t["tau_m"], t["lam"], t["K"], out=out)
    want = run_ref(A, params, x)
    for key in KEYS:
        assert res[key].ptr == out[key].data_ptr()
        assert_close32(out[key].numpy(), want[key], rtol=5e-5, name=key)


@pytest.mark.parametrize("bad", ["m_c", "m_t", "j_c", "tau_m", "lam", "K"])
def test_wrong_shape_or_dtype_names_argument(params, device, rng, bad):
    model = make_model(params.torque_map(), params, device)
    x = {k: to_wp(v, device) for k, v in random_inputs(rng, 8).items()}
    args = ("m_c", "m_t", "j_c", "tau_m", "lam", "K")
    wrong = dict(x)
    wrong[bad] = wp.zeros((8, D + 1) if bad != "K" else (9,), dtype=float, device=device)
    with pytest.raises(ValueError, match=f"^{bad}: expected shape"):
        model(*(wrong[a] for a in args))
    wrong[bad] = torch.zeros(tuple(x[bad].shape), dtype=torch.float64)
    with pytest.raises(ValueError, match=f"^{bad}: expected torch dtype torch.float32"):
        model(*(wrong[a] for a in args))


def test_bad_out_and_bad_radii_rejected(params, device, rng):
    model = make_model(params.torque_map(), params, device)
    x = [to_wp(v, device) for v in random_inputs(rng, 8).values()]
    with pytest.raises(ValueError, match=r"^dtau: expected shape \(8, 10\)"):
        model(*x, out={"dtau": wp.zeros((8, 3), dtype=float, device=device)})
    with pytest.raises(ValueError, match="^r_m: expected 5 entries"):
        ErrorModel(Transmission(params.torque_map(), NUM_LEGS, device), [0.015] * 4, params.tendon_stage,
                   params.upstream)
