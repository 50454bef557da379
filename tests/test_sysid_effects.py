"""Effect library: null value = identity (exactly), each effect's equation, candidate vectorisation,
and the workbench chain at null = the kernels' NumPy reference chain (chain_ref)."""

from __future__ import annotations

import numpy as np
import pytest

from legged_tendon.kernels import transmission_ref as tr
from legged_tendon.sysid.bound import controller_bound
from legged_tendon.sysid.chain import ChainInputs, run_chain
from legged_tendon.actuator.effects import EffectInstance, effect_names, get_effect
from legged_tendon.actuator.effects.base import SIGN_VELOCITY

T = 300
DT = 0.002
NAMES = [f"{leg}_{j}" for leg in ("left", "right") for j in ("hip_pitch", "hip_roll", "hip_yaw", "knee_pitch",
                                                              "ankle_pitch")]


def make_inputs(params, rng, elastic="stretch") -> ChainInputs:
    t = np.arange(T) * DT
    D = 10
    peak = np.tile(params.peak_torque, 2)
    q = 0.3 * np.sin(2 * np.pi * (2.5 + 0.3 * np.arange(D)) * t[:, None] + rng.uniform(0, 6, D))
    qd = np.gradient(q, DT, axis=0)
    tau_cmd = peak * (0.7 * np.sin(2 * np.pi * 3.1 * t[:, None] + rng.uniform(0, 6, D))
                      + 0.3 * rng.uniform(-1, 1, (T, D)))
    m_pos = tr.joint_to_motor_pos(q, params.torque_map(), 2)
    b = controller_bound(params, q, qd, m_pos, np.zeros((T, D)))["tau_m_bound"]
    return ChainInputs.build(params, tau_cmd=tau_cmd, bound=b, q=q, qd=qd, dt=DT, joint_names=NAMES, elastic=elastic)


def applicable_joints(inp, eff):
    return [j for j in range(inp.D) if eff.applicable(inp, j)]


def _interior(eff, rng):
    """Random parameter vectors strictly away from the null, inside the generator ranges."""
    return eff.random_params(rng, None, 0)


@pytest.mark.parametrize("elastic", ["stretch", "none"])
@pytest.mark.parametrize("name", effect_names())
def test_null_value_is_identity(params, rng, name, elastic):
    inp = make_inputs(params, rng, elastic)
    eff = get_effect(name)
    nominal, _ = run_chain(inp, [])
    joints = applicable_joints(inp, eff)
    assert joints, f"{name} applies to no joint"
    for j in joints:
        theta = np.stack([eff.null(), _interior(eff, rng)])
        sig, _ = run_chain(inp, [EffectInstance(eff, j, eff.null())], [theta], C=2)
        out, ref = sig.outputs(), nominal.outputs()
        for ch in ref:
            assert np.array_equal(out[ch][0], ref[ch][0]), f"{name}@{NAMES[j]} null changes {ch}"
        changed = [ch for ch in ref if not np.array_equal(out[ch][1], ref[ch][0])]
        assert set(changed) <= set(eff.channels) | {"tau_m", "tau_j", "enc_err"}
        assert changed, f"{name}@{NAMES[j]} away from its null changes nothing"
        assert set(changed) <= set(eff.channels), f"{name} changes {changed}, declares {eff.channels}"


def test_candidate_rows_match_single_evaluations(params, rng):
    inp = make_inputs(params, rng)
    for name in effect_names():
        eff = get_effect(name)
        j = applicable_joints(inp, eff)[0]
        thetas = np.stack([_interior(eff, rng) for _ in range(3)])
        sig, _ = run_chain(inp, [EffectInstance(eff, j, thetas[0])], [thetas], C=3)
        for c in range(3):
            one, _ = run_chain(inp, [EffectInstance(eff, j, thetas[c])])
            for ch, v in one.outputs().items():
                np.testing.assert_allclose(sig.outputs()[ch][c], v[0], rtol=0, atol=1e-12, err_msg=f"{name} {ch}")


def _nominal_expected(params, inp):
    """The nominal chain written out: clip, attenuation, torque map, encoder stretch of tau[t-1]."""
    u = np.clip(inp.tau_cmd, -inp.bound, inp.bound)
    lam = np.tile(params.lam, 2)
    tau_m = u * (1 - lam)
    tau_j = tr.motor_to_joint_torque(tau_m, params.torque_map(), 2)
    prev = np.vstack([tau_m[:1], tau_m[:-1]])
    r2 = np.tile(params.r_m, 2) ** 2
    comp = np.where(np.tile(params.tendon_stage > 0, 2), 1.0 / (params.K * np.where(r2 > 0, r2, 1.0)), 0.0)
    return u, tau_m, tau_j, prev * comp


def test_nominal_chain_equations(params, rng):
    inp = make_inputs(params, rng)
    sig, _ = run_chain(inp, [])
    _, tau_m, tau_j, enc = _nominal_expected(params, inp)
    np.testing.assert_allclose(sig.tau_m[0], tau_m, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(sig.tau_j_meas[0], tau_j, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(sig.enc[0], enc, rtol=1e-13, atol=1e-15)


def test_nominal_chain_matches_chain_ref(params, rng):
    """Each sample as one env of the simulator's chain (T mode, measured encoders): same bound, torques."""
    wp = pytest.importorskip("warp")
    wp.config.log_level = wp.LOG_WARNING
    wp.init()
    from legged_tendon.kernels.chain import ActuatorChain, ChainConfig
    from legged_tendon.kernels.chain_ref import actuator_chain_ref

    inp = make_inputs(params, rng)
    chain = ActuatorChain(params, ChainConfig(control_type="T", action_scale=(1.0,) * 5, elastic="none"), num_envs=T,
                          device="cpu")
    m_meas = tr.joint_to_motor_pos(inp.q, params.torque_map(), 2) + 0.01 * rng.standard_normal((T, 10))
    tau_prev = 0.5 * inp.tau_cmd[::-1]
    ref = actuator_chain_ref(chain, inp.q, inp.qd, inp.tau_cmd, tau_prev, m_meas=m_meas)
    b = controller_bound(params, inp.q, inp.qd, m_meas, tau_prev)
    mine, _ = run_chain(inp.with_signals(bound=b["tau_m_bound"]), [])
    np.testing.assert_allclose(b["tau_m_bound"], ref["tau_m_bound"], rtol=1e-6)
    np.testing.assert_allclose(b["tau_j_safe"], ref["tau_j_safe"], rtol=1e-6)
    np.testing.assert_allclose(mine.tau_m[0], ref["tau_m"], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(mine.tau_j_meas[0], ref["tau_j"], rtol=1e-6, atol=1e-9)


def _one(inp, name, j, theta):
    sig, _ = run_chain(inp, [EffectInstance(get_effect(name), j, np.asarray(theta, float))])
    return sig


def test_command_stage_equations(params, rng):
    inp = make_inputs(params, rng)
    u0, _, _, _ = _nominal_expected(params, inp)
    lam = np.tile(params.lam, 2)
    j = 3
    x = inp.tau_cmd[:, j]
    # delay of exactly 3 samples: u'(t) = u(t - 3), the first sample held before the start
    sig = _one(inp, "delay", j, [3 * DT])
    shifted = np.concatenate([np.repeat(x[:1], 3), x[:-3]])
    np.testing.assert_allclose(sig.tau_m[0, :, j], np.clip(shifted, -inp.bound[:, j], inp.bound[:, j]) * (1 - lam[j]),
                               rtol=1e-12)
    # half-sample delay: mean of neighbours
    sig = _one(inp, "delay", j, [0.5 * DT])
    half = 0.5 * (x + np.concatenate([x[:1], x[:-1]]))
    np.testing.assert_allclose(sig.tau_m[0, 1:, j], np.clip(half, -inp.bound[:, j], inp.bound[:, j])[1:] * (1 - lam[j]),
                               rtol=1e-12)
    # first-order lag, backward Euler, starting in steady state
    tm = 0.02
    a = tm / (tm + DT)
    y = np.empty(T)
    prev = x[0]
    for t in range(T):
        prev = a * prev + (1 - a) * x[t]
        y[t] = prev
    sig = _one(inp, "motor_lag", j, [tm])
    np.testing.assert_allclose(sig.tau_m[0, :, j], np.clip(y, -inp.bound[:, j], inp.bound[:, j]) * (1 - lam[j]),
                               rtol=1e-10)
    # other columns untouched
    np.testing.assert_array_equal(np.delete(sig.tau_m[0], j, axis=1), np.delete(u0 * (1 - lam), j, axis=1))


def test_motor_stage_equations(params, rng):
    inp = make_inputs(params, rng)
    u0, _, _, _ = _nominal_expected(params, inp)
    lam = np.tile(params.lam, 2)
    peak = np.tile(params.peak_torque, 2)
    j = 4
    # dead zone on the clipped command (the driver receives it; as the simulator's plant), on the
    # column that clips most often so that the order of clip and dead zone matters
    jd = int(np.argmax((np.abs(inp.tau_cmd) > inp.bound).sum(axis=0)))
    sig = _one(inp, "dead_zone", jd, [2.0])
    dz = lambda v: np.sign(v) * np.maximum(np.abs(v) - 2.0, 0)
    np.testing.assert_allclose(sig.tau_m[0, :, jd], dz(u0[:, jd]) * (1 - lam[jd]), rtol=1e-12)
    before_clip = np.clip(dz(inp.tau_cmd[:, jd]), -inp.bound[:, jd], inp.bound[:, jd])
    assert np.any(np.abs(before_clip - dz(u0[:, jd])) > 1.0), "test inputs never clip: the stage is not tested"
    np.testing.assert_array_equal(np.delete(sig.tau_m[0], jd, axis=1), np.delete(u0 * (1 - lam), jd, axis=1))
    sig = _one(inp, "current_saturation", j, [0.5])
    np.testing.assert_allclose(sig.tau_m[0, :, j], np.clip(u0[:, j], -0.5 * peak[j], 0.5 * peak[j]) * (1 - lam[j]))
    assert np.any(np.abs(u0[:, j]) > 0.5 * peak[j]), "test inputs never reach the limit"
    g = 0.08
    A = params.torque_map()
    w = (inp.qd[:, 5:] @ A)[:, j - 5] if j >= 5 else (inp.qd[:, :5] @ A)[:, j]
    cap = peak[j] * np.maximum(1 - g * np.abs(w), 0)
    want = np.where(u0[:, j] * w > 0, np.clip(u0[:, j], -cap, cap), u0[:, j])
    sig = _one(inp, "torque_speed_saturation", j, [g])
    np.testing.assert_allclose(sig.tau_m[0, :, j], want * (1 - lam[j]))


def test_transmission_and_joint_equations(params, rng):
    inp = make_inputs(params, rng)
    _, tau_m, tau_j, enc = _nominal_expected(params, inp)
    k = np.tile(params.k, 2)
    j = 8  # right knee (coupled row, tendon joint)
    s = np.tanh(inp.qd[:, j] / SIGN_VELOCITY)
    # coupling error on the right knee row: coupled columns 5 + (0, 3, 4)
    d = np.array([0.05, -0.04, 0.07])
    sig = _one(inp, "coupling_error", j, d)
    want = tau_j[:, j] + k[j] * (d[0] * tau_m[:, 5] + d[1] * tau_m[:, 8] + d[2] * tau_m[:, 9])
    np.testing.assert_allclose(sig.tau_j_meas[0, :, j], want, rtol=1e-12)
    for i, c in enumerate((5, 8, 9)):
        np.testing.assert_allclose(sig.enc[0, :, c], enc[:, c] + k[j] * d[i] * inp.q[:, j], rtol=1e-12, atol=1e-15)
    # asymmetric efficiency (regularised switch)
    w = 0.5 + 0.5 * np.tanh(inp.qd[:, j] * np.sign(tau_j[:, j]) / SIGN_VELOCITY)
    sig = _one(inp, "asymmetric_efficiency", j, [0.2, 0.05])
    np.testing.assert_allclose(sig.tau_j_meas[0, :, j], tau_j[:, j] * (1 - w * 0.2 + (1 - w) * 0.05 / 0.95), rtol=1e-12)
    # capstan friction
    sig = _one(inp, "capstan_friction", j, [0.1, 5.0])
    np.testing.assert_allclose(sig.tau_j_meas[0, :, j], tau_j[:, j] - 0.1 * np.maximum(5.0, np.abs(tau_j[:, j])) * s,
                               rtol=1e-12)
    # Coulomb + viscous, Stribeck
    sig = _one(inp, "coulomb_viscous", j, [2.0, 0.5])
    np.testing.assert_allclose(sig.tau_j_meas[0, :, j], tau_j[:, j] - 2.0 * s - 0.5 * inp.qd[:, j], rtol=1e-12)
    sig = _one(inp, "stribeck", j, [1.0, 2.0, 0.3, 0.4])
    fr = (1.0 + 2.0 * np.exp(-(inp.qd[:, j] / 0.3) ** 2)) * s + 0.4 * inp.qd[:, j]
    np.testing.assert_allclose(sig.tau_j_meas[0, :, j], tau_j[:, j] - fr, rtol=1e-12)
    # sensor offset / scale: only the reading changes, not the torque at the joint
    sig = _one(inp, "sensor_offset_scale", j, [0.1, -1.5])
    np.testing.assert_allclose(sig.tau_j_meas[0, :, j], 1.1 * tau_j[:, j] - 1.5, rtol=1e-12)
    np.testing.assert_allclose(sig.tau_j[0, :, j], tau_j[:, j], rtol=1e-12)


def test_encoder_stage_equations(params, rng):
    inp = make_inputs(params, rng)
    _, tau_m, _, enc = _nominal_expected(params, inp)
    prev = np.vstack([tau_m[:1], tau_m[:-1]])
    j = 3
    r = params.r_m[3]
    sig = _one(inp, "tendon_stiffness", j, [2.0])
    np.testing.assert_allclose(sig.enc[0, :, j], enc[:, j] + (0.5 - 1.0) * prev[:, j] / (params.K * r**2), rtol=1e-12)
    sig = _one(inp, "tendon_slack", j, [0.001])
    tw = 0.01 * params.peak_torque[3]
    np.testing.assert_allclose(sig.enc[0, :, j], enc[:, j] + 0.001 / r * np.tanh(prev[:, j] / tw), rtol=1e-12)
    # backlash: play operator on the drum position y = (A^T q)_j, gain 5
    b = 0.04
    y = inp.q[:, :5] @ params.torque_map()[:, 3]
    o, out = 0.0, np.empty(T)
    for t in range(T):
        o = min(max(o + 5.0 * (y[t] - y[t - 1] if t else 0.0), -b / 2), b / 2)
        out[t] = o
    sig = _one(inp, "backlash", j, [b])
    np.testing.assert_allclose(sig.enc[0, :, j], enc[:, j] + out, rtol=1e-12, atol=1e-15)
    assert np.ptp(out) > 0.9 * b, "the test motion never crosses the gap"


def test_applicability(params, rng):
    inp = make_inputs(params, rng)
    tendon = {3, 4, 8, 9}
    for name in ("capstan_friction", "tendon_stiffness", "tendon_slack"):
        assert set(applicable_joints(inp, get_effect(name))) == tendon
    assert set(applicable_joints(inp, get_effect("coupling_error"))) == {0, 3, 4, 5, 8, 9}
    assert len(applicable_joints(inp, get_effect("coulomb_viscous"))) == 10
