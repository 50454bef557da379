"""Torque-bound kernels: the joint bound interval (4 modes), the motor-space box mapping of an interval,
clip + soft-limit penalty and bound metrics, against the NumPy reference, hand-computed numbers (issue 13's
audit cases among them), non-finite inputs and physical properties."""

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
SYMMETRIC = ("paper", "power_conserving", "static")
SIGNS = ("abs", "signed")
MAPPINGS = ("abs", "inscribed")
KNEE = 3
# the knee, written out from actuators.toml: k = 3, P = 450 W, motor peak 60 N*m, w_max = 30 rad/s
K_KNEE, P_KNEE, PK_KNEE, W_KNEE = 3.0, 450.0, 60.0, 30.0
CAP_KNEE = K_KNEE * PK_KNEE  # 180 N*m joint peak
EPS = 0.05
F32_TINY = float(np.finfo(np.float32).tiny)  # smallest normal float32


@pytest.fixture(scope="module")
def joint_args(params, device) -> dict[str, np.ndarray]:
    """Per-joint parameters tiled over both legs, (D,) each."""
    t = lambda x: np.tile(np.asarray(x, dtype=np.float64), NUM_LEGS)
    return {"k": t(params.k), "p_limit": t(params.power_limit), "peak": t(params.peak_torque),
            "w_max": t(params.max_speed)}


def test_knee_numbers_are_the_files(joint_args):
    assert (joint_args["k"][KNEE], joint_args["p_limit"][KNEE], joint_args["peak"][KNEE],
            joint_args["w_max"][KNEE]) == (K_KNEE, P_KNEE, PK_KNEE, W_KNEE)


def kernel_bound(joint_args, device, qd, dtau, eps, mode, delta_sign="abs") -> tuple[np.ndarray, np.ndarray]:
    ja = {k: to_wp(v, device) for k, v in joint_args.items()}
    lo, hi = joint_torque_bound(to_wp(qd, device), to_wp(dtau, device), ja["k"], ja["p_limit"], ja["peak"],
                                ja["w_max"], to_wp(eps, device), mode=mode, delta_sign=delta_sign)
    return lo.numpy().astype(np.float64), hi.numpy().astype(np.float64)


def ref_bound(joint_args, qd, dtau, eps, mode, delta_sign="abs") -> tuple[np.ndarray, np.ndarray]:
    f = lambda a: np.asarray(a, dtype=np.float32).astype(np.float64)
    return ref.joint_torque_bound(f(qd), f(dtau), joint_args["k"], joint_args["p_limit"], joint_args["peak"],
                                  joint_args["w_max"], f(eps), mode, delta_sign)


def one_joint(joint: int, qd: float, dtau: float) -> tuple[np.ndarray, np.ndarray]:
    qdv, dv = np.zeros((1, D)), np.zeros((1, D))
    qdv[0, joint], dv[0, joint] = qd, dtau
    return qdv, dv


def knee(joint_args, device, qd, dtau, mode, delta_sign="abs", eps=EPS) -> tuple[float, float]:
    """(lo, hi) of the left knee from the kernel, after checking the reference gives the same."""
    qdv, dv = one_joint(KNEE, qd, dtau)
    e = np.array([eps])
    lo, hi = kernel_bound(joint_args, device, qdv, dv, e, mode, delta_sign)
    rlo, rhi = ref_bound(joint_args, qdv, dv, e, mode, delta_sign)
    np.testing.assert_allclose([lo[0, KNEE], hi[0, KNEE]], [rlo[0, KNEE], rhi[0, KNEE]], rtol=1e-5, atol=1e-4)
    return float(lo[0, KNEE]), float(hi[0, KNEE])


def edge_speeds(joint_args) -> np.ndarray:
    """Per column: 0, +-w_max/k (no-load speed), beyond it (1.2x and 2.5x, both signs)."""
    w = joint_args["w_max"] / joint_args["k"]
    return np.stack([0 * w, w, -w, 1.2 * w, -1.2 * w, 2.5 * w, -2.5 * w, 2.0 * w, -2.0 * w])


# ---------------------------------------------------------------------------------------- joint bound
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("delta_sign", SIGNS)
def test_joint_bound_matches_reference(joint_args, device, rng, mode, delta_sign):
    qd = rng.uniform(-40.0, 40.0, size=(N_ENVS, D))  # both signs, beyond the motors' no-load speed
    edges = edge_speeds(joint_args)
    qd[: len(edges)] = edges
    dtau = rng.uniform(-30.0, 30.0, size=(N_ENVS, D))
    dtau[: len(edges)] = 0.0
    dtau[len(edges): 2 * len(edges)] = rng.uniform(-80.0, 80.0, size=(len(edges), D))  # empty intervals
    qd[len(edges): 2 * len(edges)] = edges
    qd[40, :3], qd[41, 3:6], qd[42, 6:] = np.nan, np.inf, -np.inf  # unknown speed
    dtau[43, :4], dtau[44, 4:] = np.nan, np.inf                     # unknown torque error
    eps = rng.uniform(0.01, 0.1, size=N_ENVS)
    eps[45] = F32_TINY  # the smallest eps the wrapper accepts
    got_lo, got_hi = kernel_bound(joint_args, device, qd, dtau, eps, mode, delta_sign)
    want_lo, want_hi = ref_bound(joint_args, qd, dtau, eps, mode, delta_sign)
    scale = float(np.max(joint_args["k"] * joint_args["peak"]))
    assert_close32(got_hi, want_hi, scale=scale, name=f"{mode} hi")
    assert_close32(got_lo, want_lo, scale=scale, name=f"{mode} lo")
    assert np.all(np.isfinite(got_lo)) and np.all(np.isfinite(got_hi))
    assert np.all(got_lo <= got_hi)
    np.testing.assert_array_equal(got_hi[40, :3], 0.0)
    np.testing.assert_array_equal(got_lo[43, :4], 0.0)
    if mode in SYMMETRIC:
        np.testing.assert_array_equal(got_lo, -got_hi)
    else:  # the DC line gives intervals that do not contain 0 (both sides of it)
        assert np.any(got_hi < 0.0) and np.any(got_lo > 0.0)


@pytest.mark.parametrize("qd, dtau, expected", [
    # knee: k = 3, P = 450 W, motor peak 60 N*m (cap k*peak = 180 N*m), w_max = 30 rad/s, eps = 0.05 rad/s.
    # The symmetric modes give [-hi, hi]; the DC line hi = 180 min(1, 1 - qd/10), lo = -180 min(1, 1 + qd/10),
    # then the margin k|dtau| off both ends, an empty interval -> its midpoint, ends capped at +-180.
    (25.0, 2.0, {"paper": 450 * 9 / 25.05 - 6, "power_conserving": 450 / 25.05 - 6, "static": 180.0,
                 # DC: [-180, -270] -> [-174, -276]: empty, midpoint -225, capped -180
                 "dc_motor": (-180.0, -180.0)}),
    (5.0, 2.0, {"paper": 180.0 - 6, "power_conserving": 450 / 5.05 - 6, "static": 180.0,
                "dc_motor": (-180.0 + 6, 90.0 - 6)}),
    (-5.0, -2.0, {"paper": 180.0 - 6, "power_conserving": 450 / 5.05 - 6, "static": 180.0,
                  "dc_motor": (-90.0 + 6, 180.0 - 6)}),
    (0.0, 0.0, {"paper": 180.0, "power_conserving": 180.0, "dc_motor": (-180.0, 180.0), "static": 180.0}),
])
@pytest.mark.parametrize("mode", MODES)
def test_joint_bound_hand_computed(joint_args, device, qd, dtau, expected, mode):
    want = expected[mode]
    lo_w, hi_w = want if isinstance(want, tuple) else (-want, want)
    lo, hi = knee(joint_args, device, qd, dtau, mode)
    np.testing.assert_allclose([lo, hi], [lo_w, hi_w], rtol=1e-5)


def test_dc_motor_four_quadrant_audit_cases(joint_args, device):
    """Issue 13: at knee qd = 5 rad/s the torque-speed line allows [-180, 90] N*m (motoring limited by the
    back-EMF, 180 (1 - 3*5/30) = 90; braking by the peak current, -180), not [-90, 90]; beyond the no-load
    speed w_max / k = 10 rad/s it allows braking only: at qd = 12 rad/s, hi = 180 (1 - 3*12/30) = -36 and
    lo = -180, i.e. [-180, -36] (not [0, 0]); mirrored for negative speeds."""
    assert K_KNEE * 5.0 / W_KNEE == 0.5 and CAP_KNEE * (1 - K_KNEE * 12.0 / W_KNEE) == pytest.approx(-36.0)
    for qd, want in ((5.0, (-180.0, 90.0)), (12.0, (-180.0, -36.0)), (-5.0, (-90.0, 180.0)), (-12.0, (36.0, 180.0)),
                     (10.0, (-180.0, 0.0)), (-10.0, (0.0, 180.0)), (20.0, (-180.0, -180.0)), (0.0, (-180.0, 180.0))):
        np.testing.assert_allclose(knee(joint_args, device, qd, 0.0, "dc_motor"), want, rtol=1e-6, atol=1e-4,
                                   err_msg=f"qd = {qd}")
    # the error margin k|dtau| = 3 * 4 = 12 N*m comes off both ends
    np.testing.assert_allclose(knee(joint_args, device, 12.0, 4.0, "dc_motor"), (-168.0, -48.0), rtol=1e-6)
    # margin larger than the interval: [-180 + 150, 90 - 150] = [-30, -60] is empty -> midpoint -45
    np.testing.assert_allclose(knee(joint_args, device, 5.0, 50.0, "dc_motor"), (-45.0, -45.0), rtol=1e-6)


def test_signed_delta_is_capped_at_the_joint_peak(joint_args, device):
    """Issue 13: delta_sign "signed" with dtau = -10 N*m raises the bound by k*10 = 30 N*m; at rest that
    would be 180 + 30 = 210 N*m, above the knee's joint peak k tau_pk = 180: every end is capped at 180."""
    for mode in ("paper", "power_conserving", "dc_motor"):
        np.testing.assert_allclose(knee(joint_args, device, 0.0, -10.0, mode, "signed"), (-180.0, 180.0),
                                   rtol=1e-6, err_msg=mode)
    # at speed the raised bound is kept where it stays under the peak: paper at 25 rad/s 161.68 + 30 -> 180
    hi_p = P_KNEE * 9 / (25.0 + EPS)
    assert hi_p + 30.0 > CAP_KNEE
    np.testing.assert_allclose(knee(joint_args, device, 25.0, -10.0, "paper", "signed"), (-180.0, 180.0), rtol=1e-6)
    np.testing.assert_allclose(knee(joint_args, device, 25.0, -5.0, "paper", "signed"), (-hi_p - 15, hi_p + 15),
                               rtol=1e-5)
    # DC line at 5 rad/s: [-180 - 30, 90 + 30] -> [-180, 120]
    np.testing.assert_allclose(knee(joint_args, device, 5.0, -10.0, "dc_motor", "signed"), (-180.0, 120.0), rtol=1e-6)
    # abs never raises it
    np.testing.assert_allclose(knee(joint_args, device, 0.0, -10.0, "paper", "abs"), (-150.0, 150.0), rtol=1e-6)


def test_delta_sign_signed_raises_bound_for_negative_error(joint_args, device):
    signed = knee(joint_args, device, 25.0, -2.0, "paper", "signed")[1]
    absol = knee(joint_args, device, 25.0, -2.0, "paper", "abs")[1]
    np.testing.assert_allclose(signed, 450 * 9 / 25.05 + 6, rtol=1e-5)
    np.testing.assert_allclose(absol, 450 * 9 / 25.05 - 6, rtol=1e-5)


@pytest.mark.parametrize("mode", ["paper", "power_conserving", "dc_motor"])
def test_bound_saturates_at_zero(joint_args, device, mode):
    """A torque error larger than the capacity gives a zero-width interval at the capacity's midpoint: 0 for
    the symmetric modes; the DC line at 10 rad/s is [-180, 0], midpoint -90."""
    lo, hi = knee(joint_args, device, 10.0, 500.0, mode)
    want = -90.0 if mode == "dc_motor" else 0.0
    assert lo == hi == pytest.approx(want, abs=1e-4)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("delta_sign", SIGNS)
def test_nonfinite_speed_or_error_gives_no_torque(joint_args, device, mode, delta_sign):
    """An unknown speed (NaN, +-inf) or torque error gives the interval [0, 0] (no torque allowed), never the
    full peak (the paper mode's min(NaN, cap) used to return the cap)."""
    vals = (np.nan, np.inf, -np.inf)
    qd = np.zeros((6, D))
    dtau = np.zeros((6, D))
    for r, v in enumerate(vals):
        qd[r], dtau[r + 3] = v, v
    lo, hi = kernel_bound(joint_args, device, qd, dtau, np.full(6, EPS), mode, delta_sign)
    rlo, rhi = ref_bound(joint_args, qd, dtau, np.full(6, EPS), mode, delta_sign)
    for arr in (lo, hi, rlo, rhi):
        np.testing.assert_array_equal(arr, 0.0)


def test_eps_is_checked(joint_args, device):
    """eps must be finite and > 0 (one-line ValueError naming it); the smallest positive normal float32 is
    accepted and gives the peak at rest (P k^2 / eps overflows to inf, capped)."""
    qd, dt = np.zeros((2, D)), np.zeros((2, D))
    for bad in (0.0, -0.01, np.nan, np.inf):
        with pytest.raises(ValueError, match=r"^eps: expected finite values > 0 rad/s") as ei:
            kernel_bound(joint_args, device, qd, dt, np.array([EPS, bad]), "paper")
        assert "\n" not in str(ei.value) and "env 1" in str(ei.value)
    for mode in MODES:
        lo, hi = kernel_bound(joint_args, device, qd, dt, np.full(2, F32_TINY), mode)
        np.testing.assert_allclose(hi, np.tile(joint_args["k"] * joint_args["peak"], (2, 1)), rtol=1e-6)
        np.testing.assert_array_equal(lo, -hi)
    # the device function's own guard (used where the host check cannot run, e.g. inside a graph capture):
    # eps <= 0 or non-finite gives [0, 0]
    for bad in (0.0, -0.01, np.nan):
        lo, hi = ref_bound(joint_args, np.ones((1, D)), np.zeros((1, D)), np.array([bad]), "paper")
        np.testing.assert_array_equal(hi, 0.0)


@settings(max_examples=20, deadline=None)
@given(qd=arrays(np.float64, (64, D), elements=st.floats(-60.0, 60.0, allow_nan=False)),
       dtau=st.floats(0.0, 50.0))
def test_bound_properties(joint_args, device, qd, dtau):
    """-k peak <= lo <= hi <= k peak. Symmetric modes: lo = -hi >= ... even in qd, hi non-increasing in |qd|.
    DC line: both ends non-increasing in qd, mirror-symmetric (lo(-qd) = -hi(qd)). Every mode: the width
    non-increasing in |dtau| (abs)."""
    eps = np.full(64, EPS)
    cap = joint_args["k"] * joint_args["peak"]
    d = np.full_like(qd, dtau)
    for mode in MODES:
        lo, hi = kernel_bound(joint_args, device, qd, d, eps, mode)
        assert np.all(lo <= hi) and np.all(hi <= cap * (1 + 1e-6)) and np.all(lo >= -cap * (1 + 1e-6))
        mlo, mhi = kernel_bound(joint_args, device, -qd, -d, eps, mode)
        if mode in SYMMETRIC:
            np.testing.assert_array_equal(lo, -hi)
            np.testing.assert_allclose(mhi, hi)
            order = np.argsort(np.abs(qd), axis=0)
            assert np.all(np.diff(np.take_along_axis(hi, order, axis=0), axis=0) <= 1e-4 * cap)
        else:
            np.testing.assert_allclose(mlo, -hi, atol=1e-4)
            np.testing.assert_allclose(mhi, -lo, atol=1e-4)
            order = np.argsort(qd, axis=0)
            for end in (lo, hi):
                assert np.all(np.diff(np.take_along_axis(end, order, axis=0), axis=0) <= 1e-4 * cap)
        more_lo, more_hi = kernel_bound(joint_args, device, qd, d + 1.0, eps, mode)
        assert np.all(more_hi - more_lo <= hi - lo + 1e-4)


def test_power_conserving_mode_conserves_power(joint_args, device):
    """At the power_conserving bound the joint power |tau_j qd| never exceeds P_limit, and (uncoupled
    joint, theta_dot_m = k qd, tau_m = tau_j / k) the motor power equals it. The paper's k^2 bound
    lets the knee (k = 3) deliver ~k^2 = 9 times the motor's power limit."""
    qd = np.tile(np.linspace(0.0, 40.0, 401)[:, None], (1, D))
    eps = np.full(qd.shape[0], EPS)
    k, P = joint_args["k"], joint_args["p_limit"]
    _, b = kernel_bound(joint_args, device, qd, np.zeros_like(qd), eps, "power_conserving")
    joint_power = b * qd
    motor_power = (b / k) * (k * qd)
    assert np.all(joint_power <= P * (1 + 1e-6))
    np.testing.assert_allclose(motor_power, joint_power, rtol=1e-6)
    assert np.all(joint_power[-1] > 0.95 * P)  # power-limited, not peak-limited, at high speed
    _, paper = kernel_bound(joint_args, device, qd, np.zeros_like(qd), eps, "paper")
    assert (paper[:, KNEE] * qd[:, KNEE]).max() > 8.9 * P[KNEE]


def test_joint_bound_rejects_bad_arguments(joint_args, device):
    ja = {k: to_wp(v, device) for k, v in joint_args.items()}
    qd, dt, eps = (wp.zeros((4, D), dtype=float, device=device), wp.zeros((4, D), dtype=float, device=device),
                   wp.full(4, EPS, dtype=float, device=device))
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
    with pytest.raises(ValueError, match=r"^eps: expected finite values > 0"):
        joint_torque_bound(qd, dt, *args, wp.zeros(4, dtype=float, device=device))
    with pytest.raises(ValueError, match="^qd: expected torch dtype torch.float32"):
        joint_torque_bound(torch.zeros((4, D), dtype=torch.float64), dt, *args, eps)
    with pytest.raises(ValueError, match=r"^out_lo: expected shape \(4, 10\)"):
        joint_torque_bound(qd, dt, *args, eps, out_lo=wp.zeros((4, 9), dtype=float, device=device))


def test_joint_bound_torch_float32(joint_args, device, rng):
    qd = rng.uniform(-20, 20, size=(32, D))
    dtau = rng.uniform(-5, 5, size=(32, D))
    t = lambda x: torch.from_numpy(np.asarray(x, dtype=np.float32))
    out, out_lo = torch.zeros((32, D), dtype=torch.float32), torch.zeros((32, D), dtype=torch.float32)
    joint_torque_bound(t(qd), t(dtau), *(t(joint_args[k]) for k in ("k", "p_limit", "peak", "w_max")),
                       t(np.full(32, EPS)), mode="dc_motor", out=out, out_lo=out_lo)
    want_lo, want_hi = ref_bound(joint_args, qd, dtau, np.full(32, EPS), "dc_motor")
    assert_close32(out.numpy(), want_hi, scale=300.0)
    assert_close32(out_lo.numpy(), want_lo, scale=300.0)


# ---------------------------------------------------------------------------------------- motor bound
@pytest.fixture(scope="module")
def tr(params, device) -> Transmission:
    return Transmission(params.torque_map(), NUM_LEGS, device)


def kernel_motor(tr, device, hi, lo, peak, mapping) -> tuple[np.ndarray, np.ndarray]:
    m_lo, m_hi = motor_torque_bound(to_wp(hi, device), tr, to_wp(peak, device), mapping=mapping,
                                    b_j_lo=None if lo is None else to_wp(lo, device))
    return m_lo.numpy().astype(np.float64), m_hi.numpy().astype(np.float64)


def random_boxes(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Joint boxes (hi, lo): symmetric, one-sided (not containing 0), points, and a few degenerate rows."""
    c = rng.uniform(-150.0, 150.0, size=(n, D)) * rng.choice([0.0, 1.0], size=(n, D))
    h = rng.uniform(0.0, 200.0, size=(n, D))
    hi, lo = c + h, c - h
    hi[:4], lo[:4] = 0.0, 0.0            # a fully saturated joint bound maps to a zero motor bound
    hi[4:8], lo[4:8] = 60.0, 60.0         # points
    lo[8, :3], hi[9, 5:] = np.nan, np.inf  # non-finite ends: taken as 0
    lo[10], hi[10] = 50.0, -30.0          # inverted: collapses to its midpoint 10
    return hi, lo


@pytest.mark.parametrize("mapping", MAPPINGS)
def test_motor_bound_matches_reference(params, tr, device, rng, mapping):
    hi, lo = random_boxes(rng, N_ENVS)
    peak = np.tile(params.peak_torque, NUM_LEGS)
    got_lo, got_hi = kernel_motor(tr, device, hi, lo, peak, mapping)
    f = lambda a: np.asarray(a, dtype=np.float32).astype(np.float64)
    want_lo, want_hi = ref.motor_torque_bound(f(hi), params.torque_map(), params.peak_torque, mapping, NUM_LEGS,
                                              b_j_lo=f(lo))
    scale = 300.0 * np.abs(np.linalg.inv(params.torque_map())).sum()
    assert_close32(got_hi, want_hi, scale=scale, name=f"{mapping} hi")
    assert_close32(got_lo, want_lo, scale=scale, name=f"{mapping} lo")
    assert np.all(got_lo <= got_hi) and np.all(np.abs(got_hi) <= peak) and np.all(np.abs(got_lo) <= peak)
    np.testing.assert_array_equal(got_hi[:4], 0.0)
    np.testing.assert_array_equal(got_lo[:4], 0.0)
    assert np.any(got_hi < peak) and np.any(got_lo > -peak)  # the peak cap does not hide the mapping
    # a symmetric box given by its upper end alone = the same box given with lo = -hi
    sym = np.abs(hi[12:])
    s_lo, s_hi = kernel_motor(tr, device, sym, None, peak, mapping)
    e_lo, e_hi = kernel_motor(tr, device, sym, -sym, peak, mapping)
    np.testing.assert_array_equal(s_hi, e_hi)
    np.testing.assert_array_equal(s_lo, e_lo)
    np.testing.assert_array_equal(s_lo, -s_hi)


def test_the_mappings_differ_on_intervals(params, tr, device, rng):
    """The same interval boxes give different motor intervals under abs and inscribed (a kernel that ignored
    ``mapping`` would fail here and in test_motor_bound_matches_reference)."""
    hi, lo = random_boxes(rng, 256)
    big = np.full(D, 1e6)
    a_lo, a_hi = kernel_motor(tr, device, hi, lo, big, "abs")
    i_lo, i_hi = kernel_motor(tr, device, hi, lo, big, "inscribed")
    assert np.mean(np.abs(a_hi - i_hi) > 1.0) > 0.3 and np.mean(np.abs(a_lo - i_lo) > 1.0) > 0.3


def test_motor_bound_hand_computed(params, tr, device):
    """Inscribed mapping written out for the committed A: rows 3 = [1.152, 0, 0, 1.5, 1.5] (|.| sum 4.152)
    and 4 = [0, 0, 0, 1.48, -1.48] (sum 2.96); uncoupled mapping: [lo, hi] / k; a point box maps to the
    point A^-1 c under both mappings."""
    b_j = np.array([[100.0, 40.0, 30.0, 120.0, 50.0] * NUM_LEGS])
    big = np.full(D, 1e4)
    _, got = kernel_motor(tr, device, b_j, None, big, "inscribed")
    want = [min(100.0, 120.0 / 4.152), 40.0, 30.0, min(120.0 / 4.152, 50.0 / 2.96), min(120.0 / 4.152, 50.0 / 2.96)]
    np.testing.assert_allclose(got[0, :M], want, rtol=1e-5)
    diag = Transmission(np.diag(params.k), NUM_LEGS, device)
    k = np.tile(params.k, NUM_LEGS)
    lo_j = np.array([[-100.0, 10.0, -30.0, -180.0, -20.0] * NUM_LEGS])
    for mapping in MAPPINGS:
        lo, hi = kernel_motor(diag, device, b_j, lo_j, big, mapping)
        np.testing.assert_allclose(hi[0], b_j[0] / k, rtol=1e-6, err_msg=mapping)
        np.testing.assert_allclose(lo[0], lo_j[0] / k, rtol=1e-6, err_msg=mapping)
    lo, hi = kernel_motor(diag, device, b_j, lo_j, np.full(D, 35.0), "abs")
    np.testing.assert_allclose(hi[0], np.minimum(b_j[0] / k, 35.0), rtol=1e-6)
    np.testing.assert_allclose(lo[0], np.maximum(lo_j[0] / k, -35.0), rtol=1e-6)
    # knee box [-180, 90] (the DC line at 5 rad/s), other joints [0, 0]: abs gives knee motor
    # [0.3333 * -180, 0.3333 * 90] = [-60, 30], ankle motor the same (column 3 of A^-1: 1/3, 1/3), hip motor 0
    c = np.zeros((1, D))
    hi_j, lo_j = c.copy(), c.copy()
    hi_j[0, KNEE], lo_j[0, KNEE] = 90.0, -180.0
    lo, hi = kernel_motor(tr, device, hi_j, lo_j, big, "abs")
    np.testing.assert_allclose(hi[0, :M], [0, 0, 0, 30.0, 30.0], atol=1e-4)
    np.testing.assert_allclose(lo[0, :M], [0, 0, 0, -60.0, -60.0], atol=1e-4)
    # inscribed: centre A^-1 (-45 e_knee) = [0, 0, 0, -15, -15]; half-width 0 (every other joint box is a point)
    lo, hi = kernel_motor(tr, device, hi_j, lo_j, big, "inscribed")
    np.testing.assert_allclose(hi[0, :M], [0, 0, 0, -15.0, -15.0], atol=1e-4)
    np.testing.assert_allclose(lo[0, :M], [0, 0, 0, -15.0, -15.0], atol=1e-4)
    # a point box: both mappings give A^-1 c
    pt = np.array([[20.0, -5.0, 3.0, -40.0, 12.0] * NUM_LEGS])
    want = pt[0, :M] @ np.linalg.inv(params.torque_map()).T
    for mapping in MAPPINGS:
        lo, hi = kernel_motor(tr, device, pt, pt, big, mapping)
        np.testing.assert_allclose(hi[0, :M], want, atol=1e-4, err_msg=mapping)
        np.testing.assert_allclose(lo[0, :M], want, atol=1e-4, err_msg=mapping)


def vertices(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """All 2^M corners of the box [lo, hi] (M,) -> (2^M, M)."""
    pick = np.array(list(itertools.product((0, 1), repeat=lo.shape[0])), dtype=bool)
    return np.where(pick, hi, lo)


def test_box_mappings_geometry(params, tr, device, rng):
    """abs: the motor box contains A^-1 of the whole joint box (and touches it: bounding box), but its corners
    can map outside the joint box. inscribed: A maps the whole motor box inside the joint box, centre to
    centre. Joint boxes are intervals, not all containing 0."""
    A = params.torque_map()
    A_inv = np.linalg.inv(A)
    c = rng.uniform(-80.0, 80.0, size=(64, D))
    h = rng.uniform(10.0, 200.0, size=(64, D))
    hi_j, lo_j = c + h, c - h
    big = np.full(D, 1e6)
    a_lo, a_hi = kernel_motor(tr, device, hi_j, lo_j, big, "abs")
    i_lo, i_hi = kernel_motor(tr, device, hi_j, lo_j, big, "inscribed")
    exceeded = False
    f = lambda a: a.astype(np.float32).astype(np.float64)
    for e in range(64):
        for leg in range(NUM_LEGS):
            s = slice(leg * M, leg * M + M)
            tol = 1e-5 * 300.0
            pre = vertices(f(lo_j[e, s]), f(hi_j[e, s])) @ A_inv.T  # A^-1 applied to every joint-box corner
            assert np.all(pre <= a_hi[e, s] + tol) and np.all(pre >= a_lo[e, s] - tol)
            np.testing.assert_allclose(pre.max(axis=0), a_hi[e, s], atol=tol)
            np.testing.assert_allclose(pre.min(axis=0), a_lo[e, s], atol=tol)
            img = vertices(i_lo[e, s], i_hi[e, s]) @ A.T
            assert np.all(img <= hi_j[e, s] + tol) and np.all(img >= lo_j[e, s] - tol)
            np.testing.assert_allclose(A @ (0.5 * (i_lo[e, s] + i_hi[e, s])), c[e, s], atol=tol)
            out = vertices(a_lo[e, s], a_hi[e, s]) @ A.T
            exceeded |= bool(np.any(out > hi_j[e, s] + 1.0) or np.any(out < lo_j[e, s] - 1.0))
    assert exceeded, "abs mapping should allow joint torques outside the joint box at some motor-box corner"


def test_motor_bound_rejects_bad_arguments(params, tr, device):
    pk = to_wp(np.tile(params.peak_torque, NUM_LEGS), device)
    z = wp.zeros((2, D), dtype=float, device=device)
    with pytest.raises(ValueError, match="^mapping: expected one of"):
        motor_torque_bound(z, tr, pk, mapping="box")
    with pytest.raises(ValueError, match=r"^b_j: expected shape \(\*, 10\)"):
        motor_torque_bound(wp.zeros((2, 5), dtype=float, device=device), tr, pk)
    with pytest.raises(ValueError, match=r"^peak_m: expected shape \(10,\)"):
        motor_torque_bound(z, tr, to_wp(params.peak_torque, device))
    with pytest.raises(ValueError, match=r"^b_j_lo: expected shape \(2, 10\)"):
        motor_torque_bound(z, tr, pk, b_j_lo=wp.zeros((3, D), dtype=float, device=device))


# ---------------------------------------------------------------------------------------- clip + penalty
def kernel_clip(device, tau, hi, lo=None, soft=0.95) -> tuple[np.ndarray, np.ndarray]:
    c, p = clip_and_penalty(to_wp(tau, device), to_wp(hi, device), soft=soft,
                            bound_lo=None if lo is None else to_wp(lo, device))
    return c.numpy().astype(np.float64), p.numpy().astype(np.float64)


def test_clip_and_penalty_matches_reference(device, rng):
    tau = rng.uniform(-200.0, 200.0, size=(N_ENVS, D))
    c = rng.uniform(-100.0, 100.0, size=(N_ENVS, D)) * rng.choice([0.0, 1.0], size=(N_ENVS, D))
    h = rng.uniform(0.0, 150.0, size=(N_ENVS, D))
    hi, lo = c + h, c - h
    tau[0], hi[0], lo[0] = 0.0, 0.0, 0.0  # zero bound, zero command
    tau[1, :3], tau[2, 3:6], tau[3, 6:] = np.nan, np.inf, -np.inf  # non-finite commands
    f = lambda a: np.asarray(a, dtype=np.float32).astype(np.float64)
    for lo_arg in (lo, None):
        got_c, got_p = kernel_clip(device, tau, hi, lo_arg)
        want_lo = None if lo_arg is None else f(lo_arg)
        np.testing.assert_allclose(got_c, ref.clip_torque(f(tau), f(hi), want_lo), rtol=1e-7)
        assert_close32(got_p, ref.soft_limit_penalty(f(tau), f(hi), 0.95, want_lo), scale=D * 400.0, name="penalty")
        assert np.all(np.isfinite(got_c)) and np.all(np.isfinite(got_p))


def test_clip_and_penalty_hand_computed(device):
    """Symmetric [-20, 20]: |10| < 19 costs nothing, -30 costs 30 - 19 = 11. The DC line's knee interval
    [-180, 90] (centre -45, half-width 135; soft interval -45 +- 128.25 = [-173.25, 83.25]): 100 -> 90 costs
    16.75, -175 stays and costs 1.75, 0 costs nothing. One-sided [36, 180]: 0 -> 36, costing
    |0 - 108| - 0.95 * 72 = 39.6."""
    tau = np.array([[10.0, -30.0] + [0.0] * 8])
    bound = np.array([[20.0, 20.0] + [1.0] * 8])
    c, p = kernel_clip(device, tau, bound)
    np.testing.assert_allclose(c[0, :2], [10.0, -20.0])
    np.testing.assert_allclose(p[0], 30.0 - 19.0, rtol=1e-6)
    tau = np.array([[100.0, -175.0, 0.0, 0.0] + [0.0] * 6])
    hi = np.array([[90.0, 90.0, 90.0, 180.0] + [0.0] * 6])
    lo = np.array([[-180.0, -180.0, -180.0, 36.0] + [0.0] * 6])
    c, p = kernel_clip(device, tau, hi, lo)
    np.testing.assert_allclose(c[0, :4], [90.0, -175.0, 0.0, 36.0], rtol=1e-6)
    np.testing.assert_allclose(p[0], 16.75 + 1.75 + 0.0 + (108.0 - 0.95 * 72.0), rtol=1e-5)


def test_nonfinite_command_clips_to_zero_and_costs_the_width(device):
    """A NaN / inf command clips as 0 (into the interval: 36 for [36, 180]) and its penalty is the interval's
    width hi - lo (finite, never 0 for a non-degenerate interval); before, a NaN clipped to -bound at no cost."""
    tau = np.array([[np.nan, np.inf, -np.inf, np.nan] + [0.0] * 6])
    hi = np.array([[20.0, 20.0, 90.0, 180.0] + [1.0] * 6])
    lo = np.array([[-20.0, -20.0, -180.0, 36.0] + [-1.0] * 6])
    c, p = kernel_clip(device, tau, hi, lo)
    np.testing.assert_array_equal(c[0, :4], [0.0, 0.0, 0.0, 36.0])
    np.testing.assert_allclose(p[0], 40.0 + 40.0 + 270.0 + 144.0, rtol=1e-6)
    np.testing.assert_array_equal(ref.clip_torque(tau, hi, lo)[0, :4], [0.0, 0.0, 0.0, 36.0])
    np.testing.assert_allclose(ref.soft_limit_penalty(tau, hi, 0.95, lo), p, rtol=1e-7)


@settings(max_examples=25, deadline=None)
@given(tau=arrays(np.float64, (16, D), elements=st.floats(-1e3, 1e3, allow_nan=False)),
       bound=arrays(np.float64, (16, D), elements=st.floats(0.0, 500.0, allow_nan=False)),
       soft=st.floats(0.5, 1.0))
def test_clip_never_exceeds_bound(device, tau, bound, soft):
    """Symmetric bound: |clip| <= bound, and the penalty is the paper's sum_i max(|tau_i| - soft b_i, 0)."""
    c, p = kernel_clip(device, tau, bound, soft=soft)
    b32, t32 = bound.astype(np.float32), tau.astype(np.float32).astype(np.float64)
    assert np.all(np.abs(c) <= b32)
    want = np.maximum(np.abs(t32) - np.float32(soft) * b32.astype(np.float64), 0.0).sum(axis=1)
    np.testing.assert_allclose(p, want, rtol=1e-5, atol=1e-3)


def test_penalty_zero_inside_linear_outside(device):
    """One joint swept across the soft limits of [-30, 50] (centre 10, half-width 40, soft interval
    10 +- 38): 0 inside, slope 1 (per N*m) beyond either end, on the unclipped command."""
    lo_b, hi_b, soft = -30.0, 50.0, 0.95
    sweep = np.linspace(-120.0, 120.0, 241)
    tau = np.zeros((sweep.size, D))
    tau[:, 4] = sweep
    hi, lo = np.ones_like(tau), -np.ones_like(tau)
    hi[:, 4], lo[:, 4] = hi_b, lo_b
    _, p = kernel_clip(device, tau, hi, lo, soft)
    inside = np.abs(sweep - 10.0) <= soft * 40.0
    assert np.all(p[inside] == 0.0)
    np.testing.assert_allclose(p[~inside], np.abs(sweep[~inside] - 10.0) - soft * 40.0, rtol=1e-5, atol=1e-4)
    assert p[-1] > 0 and p[0] > 0  # evaluated on the unclipped command: grows beyond the clip bound


def test_clip_and_penalty_rejects_bad_arguments(device):
    z = wp.zeros((2, D), dtype=float, device=device)
    with pytest.raises(ValueError, match=r"^soft: must be in \(0, 1\]"):
        clip_and_penalty(z, z, soft=1.5)
    with pytest.raises(ValueError, match=r"^bound: expected shape \(2, 10\)"):
        clip_and_penalty(z, wp.zeros((2, 9), dtype=float, device=device))
    with pytest.raises(ValueError, match=r"^bound_lo: expected shape \(2, 10\)"):
        clip_and_penalty(z, z, bound_lo=wp.zeros((2, 9), dtype=float, device=device))
    with pytest.raises(ValueError, match=r"^penalty: expected shape \(2,\)"):
        clip_and_penalty(z, z, penalty=wp.zeros(3, dtype=float, device=device))


# ---------------------------------------------------------------------------------------- the whole path
nonfinite_or = lambda lo, hi: st.one_of(st.floats(lo, hi, allow_nan=False), st.sampled_from([np.nan, np.inf, -np.inf]))


@settings(max_examples=30, deadline=None)
@given(qd=arrays(np.float64, (8, D), elements=nonfinite_or(-50.0, 50.0)),
       dtau=arrays(np.float64, (8, D), elements=nonfinite_or(-60.0, 60.0)),
       tau=arrays(np.float64, (8, D), elements=nonfinite_or(-1e3, 1e3)),
       mode=st.sampled_from(MODES), delta_sign=st.sampled_from(SIGNS), mapping=st.sampled_from(MAPPINGS))
def test_clipped_torque_inside_motor_interval_and_peak(params, joint_args, tr, device, qd, dtau, tau, mode,
                                                       delta_sign, mapping):
    """joint bound -> motor interval -> clip, on any input (NaN / inf included): lo_m <= clipped <= hi_m,
    |clipped| <= motor peak, everything finite, the penalty >= 0."""
    eps = np.full(8, EPS)
    j_lo, j_hi = kernel_bound(joint_args, device, qd, dtau, eps, mode, delta_sign)
    peak = np.tile(params.peak_torque, NUM_LEGS)
    m_lo, m_hi = kernel_motor(tr, device, j_hi, j_lo, peak, mapping)
    c, p = kernel_clip(device, tau, m_hi, m_lo)
    p32 = peak.astype(np.float32)
    for x in (j_lo, j_hi, m_lo, m_hi, c, p):
        assert np.all(np.isfinite(x))
    assert np.all(m_lo <= c) and np.all(c <= m_hi)
    assert np.all(np.abs(c) <= p32) and np.all(p >= 0.0)


# ---------------------------------------------------------------------------------------- metrics
def test_bound_metrics(device, rng):
    tau_j = rng.uniform(-100, 100, size=(N_ENVS, D))
    qd = rng.uniform(-20, 20, size=(N_ENVS, D))
    safe = rng.uniform(0, 100, size=(N_ENVS, D))
    safe_lo = safe - rng.uniform(0, 150, size=(N_ENVS, D))
    tau_j[0, :2] = np.nan
    f = lambda a: a.astype(np.float32).astype(np.float64)
    for lo in (None, safe_lo):
        over, power = bound_metrics(to_wp(tau_j, device), to_wp(qd, device), to_wp(safe, device),
                                    tau_j_safe_lo=None if lo is None else to_wp(lo, device))
        want_over, want_power = ref.bound_metrics(f(tau_j), f(qd), f(safe), None if lo is None else f(lo))
        np.testing.assert_array_equal(over.numpy(), want_over.astype(np.float32))
        assert_close32(power.numpy(), want_power, scale=2000.0, name="power")
        np.testing.assert_array_equal(over.numpy()[0, :2], 1.0)  # an unknown torque is not inside the bound
    o, pw = bound_metrics(to_wp(np.array([[5.0, -5.0, 4.0] + [0.0] * 7]), device),
                          to_wp(np.array([[2.0, 3.0, 1.0] + [0.0] * 7]), device),
                          to_wp(np.array([[4.0, 4.0, 4.0] + [1.0] * 7]), device))
    np.testing.assert_array_equal(o.numpy()[0, :3], [1.0, 1.0, 0.0])  # |tau| = safe is not over
    np.testing.assert_allclose(pw.numpy()[0, :3], [10.0, -15.0, 4.0])
    # the DC line's interval [-180, -36]: -40 is inside, 0 (inside a symmetric +-36 bound) is over, -180 is not
    o, _ = bound_metrics(to_wp(np.array([[-40.0, 0.0, -180.0] + [0.0] * 7]), device), to_wp(np.zeros((1, D)), device),
                         to_wp(np.array([[-36.0] * 3 + [0.0] * 7]), device),
                         tau_j_safe_lo=to_wp(np.array([[-180.0] * 3 + [0.0] * 7]), device))
    np.testing.assert_array_equal(o.numpy()[0, :3], [0.0, 1.0, 0.0])
    with pytest.raises(ValueError, match=r"^tau_j_safe: expected shape \(2, 10\)"):
        bound_metrics(wp.zeros((2, D), dtype=float, device=device), wp.zeros((2, D), dtype=float, device=device),
                      wp.zeros((2, 3), dtype=float, device=device))
    with pytest.raises(ValueError, match=r"^tau_j_safe_lo: expected shape \(2, 10\)"):
        z = wp.zeros((2, D), dtype=float, device=device)
        bound_metrics(z, z, z, tau_j_safe_lo=wp.zeros((2, 3), dtype=float, device=device))
