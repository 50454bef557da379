"""Effect library: null value = identity (exactly), each effect's equation, candidate vectorisation,
the workbench chain at null = the simulator chain's NumPy backend (``numpy_chain.chain_step``), the
motor strength and initial torque of ``ChainInputs``, and the effects' signature tests."""

from __future__ import annotations

import numpy as np
import pytest

from legged_tendon.actuator.effects import EffectInstance, effect_names, get_effect
from legged_tendon.actuator.effects.base import SIGN_VELOCITY
from legged_tendon.actuator.numpy_chain import ChainInputs, chain_step, controller_bound, run_chain, workbench_spec
from legged_tendon.actuator.spec import ActuatorSpec, ChainUse
from legged_tendon.kernels import transmission_ref as tr
from legged_tendon.sysid.evidence import ResidualView
from legged_tendon.sysid.signatures import signature

T = 300
DT = 0.002
NAMES = [f"{leg}_{j}" for leg in ("left", "right") for j in ("hip_pitch", "hip_roll", "hip_yaw", "knee_pitch",
                                                              "ankle_pitch")]


def make_signals(params, rng):
    """(tau_cmd, q, qd, m_pos) of a random excitation, (T, D) each."""
    t = np.arange(T) * DT
    D = 10
    peak = np.tile(params.peak_torque, 2)
    q = 0.3 * np.sin(2 * np.pi * (2.5 + 0.3 * np.arange(D)) * t[:, None] + rng.uniform(0, 6, D))
    qd = np.gradient(q, DT, axis=0)
    tau_cmd = peak * (0.7 * np.sin(2 * np.pi * 3.1 * t[:, None] + rng.uniform(0, 6, D))
                      + 0.3 * rng.uniform(-1, 1, (T, D)))
    m_pos = tr.joint_to_motor_pos(q, params.torque_map(), 2)
    return tau_cmd, q, qd, m_pos


def make_inputs(params, rng, elastic="stretch", **kw) -> ChainInputs:
    tau_cmd, q, qd, m_pos = make_signals(params, rng)
    spec = workbench_spec(params, NAMES, elastic)
    b = controller_bound(spec, q, qd, m_pos, np.zeros_like(q))["tau_m_bound"]
    return ChainInputs.build(spec, tau_cmd=tau_cmd, bound=b, q=q, qd=qd, dt=DT, **kw)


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


def test_nominal_chain_matches_chain_step(params, rng):
    """Each sample as one env of the simulator's chain (NumPy backend of a spec built here: T mode, action
    scale 1, measured encoders): same bound, same torques, with a per-column motor strength too."""
    inp = make_inputs(params, rng)
    use = ChainUse(model="coupled", control_type="T", clip_mode=None, elastic="none", apply_motor_error=True,
                   action_scale=(1.0,) * 5)
    spec = ActuatorSpec.build(params, use, num_legs=2, joint_names=NAMES, effects=())
    assert spec.effects == () and spec.apply_err and spec.clip_mode == params.bound_mode
    m_meas = tr.joint_to_motor_pos(inp.q, params.torque_map(), 2) + 0.01 * rng.standard_normal((T, 10))
    tau_prev = 0.5 * inp.tau_cmd[::-1]
    strength = rng.uniform(0.6, 1.2, 10)
    for s in (None, strength):
        ref = chain_step(spec, inp.q, inp.qd, inp.tau_cmd, tau_prev, m_meas=m_meas,
                         strength=None if s is None else np.tile(s, (T, 1)))
        b = controller_bound(spec, inp.q, inp.qd, m_meas, tau_prev)
        mine, _ = run_chain(inp.with_signals(bound=b["tau_m_bound"], strength=np.ones(10) if s is None else s), [])
        np.testing.assert_allclose(b["tau_m_bound"], ref["tau_m_bound"], rtol=1e-12)
        np.testing.assert_allclose(b["tau_j_safe"], ref["tau_j_safe"], rtol=1e-12)
        np.testing.assert_allclose(b["dtau"], ref["dtau"], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(mine.tau_m[0], ref["tau_m"], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(mine.tau_j_meas[0], ref["tau_j"], rtol=1e-12, atol=1e-12)
        # the bound is active on part of the samples: the comparison covers the clip
        assert np.any(np.abs(inp.tau_cmd) > ref["tau_m_bound"]) and np.any(np.abs(inp.tau_cmd) < ref["tau_m_bound"])


def test_inputs_from_parameter_file_equal_workbench_spec(params, rng):
    """``ChainInputs.build(params, ...)`` (a parameter file) is the workbench spec's coupled chain."""
    tau_cmd, q, qd, m_pos = make_signals(params, rng)
    for elastic in ("none", "stretch"):
        spec = workbench_spec(params, NAMES, elastic)
        b = controller_bound(spec, q, qd, m_pos, np.zeros_like(q))["tau_m_bound"]
        kw = dict(tau_cmd=tau_cmd, bound=b, q=q, qd=qd, dt=DT)
        a, _ = run_chain(ChainInputs.build(spec, **kw), [])
        p, _ = run_chain(ChainInputs.build(params, joint_names=NAMES, elastic=elastic, **kw), [])
        for ch, v in a.outputs().items():
            np.testing.assert_array_equal(p.outputs()[ch], v, err_msg=f"{elastic} {ch}")
    # a parameter file without elastic is the rigid encoder convention
    inp = ChainInputs.build(params, tau_cmd=tau_cmd, bound=b, q=q, qd=qd, dt=DT)
    assert inp.elastic == "none" and not np.any(inp.compliance)
    assert inp.joint_names == tuple(NAMES)


def test_strength_scales_torques_and_tau_prev0_sets_first_stretch(params, rng):
    """tau_m = s (1 - lambda) clip(u, +-bound), tau_j = A tau_m for a motor strength s != 1; the encoder
    stretch of sample 0 is c * tau_prev0 (c = 1/(K r^2) on tendon motors), of sample t > 0 c * tau_m[t-1]."""
    nominal_inp = make_inputs(params, rng)
    nominal, _ = run_chain(nominal_inp, [])
    lam = np.tile(params.lam, 2)
    u = np.clip(nominal_inp.tau_cmd, -nominal_inp.bound, nominal_inp.bound)
    r2 = np.tile(params.r_m, 2) ** 2
    comp = np.where(np.tile(params.tendon_stage > 0, 2), 1.0 / (params.K * np.where(r2 > 0, r2, 1.0)), 0.0)
    assert np.count_nonzero(comp) == 4
    s_col = np.linspace(0.6, 1.3, 10)
    tau_prev0 = np.linspace(-40.0, 50.0, 10)
    for s in (0.8, s_col):
        n = nominal_inp
        built = ChainInputs.build(workbench_spec(params, NAMES, "stretch"), tau_cmd=n.tau_cmd, bound=n.bound, q=n.q,
                                  qd=n.qd, dt=DT, strength=s, tau_prev0=tau_prev0)
        np.testing.assert_array_equal(built.strength, np.broadcast_to(s, (10,)))
        np.testing.assert_array_equal(built.tau_prev0, tau_prev0)
        sig, _ = run_chain(built, [])
        tau_m = np.asarray(s) * (1.0 - lam) * u
        np.testing.assert_allclose(sig.tau_m[0], tau_m, rtol=1e-14, atol=0)
        np.testing.assert_allclose(sig.tau_m[0], np.asarray(s) * nominal.tau_m[0], rtol=1e-14, atol=0)
        tau_j = tr.motor_to_joint_torque(tau_m, params.torque_map(), 2)
        np.testing.assert_allclose(sig.tau_j_meas[0], tau_j, rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(sig.tau_j[0], tau_j, rtol=1e-13, atol=1e-12)
        # first sample: the stretch of tau_prev0, not of the first applied torque
        np.testing.assert_allclose(sig.enc[0, 0], comp * tau_prev0, rtol=1e-14, atol=0)
        np.testing.assert_allclose(sig.enc[0, 1:], comp * tau_m[:-1], rtol=1e-14, atol=0)
        assert not np.allclose(sig.enc[0, 0], comp * tau_m[0])
    # the same first-sample stretch as one step of the simulator's chain from tau_prev0 (its own encoders)
    spec = ActuatorSpec.build(params, ChainUse(control_type="T", elastic="stretch", action_scale=(1.0,) * 5),
                              joint_names=NAMES, effects=())
    one = chain_step(spec, nominal_inp.q[:1], nominal_inp.qd[:1], nominal_inp.tau_cmd[:1], tau_prev0[None])
    np.testing.assert_allclose(sig.enc[0, 0], one["enc"][0], rtol=1e-12, atol=1e-15)
    # default strength 1 and no tau_prev0: the nominal chain
    np.testing.assert_array_equal(nominal_inp.strength, np.ones(10))
    assert nominal_inp.tau_prev0 is None


def _one(inp, name, j, theta):
    """The chain with one effect added; ``theta`` a name -> value dict (others at their null) or a full vector."""
    theta = theta if isinstance(theta, dict) else np.asarray(theta, float)
    sig, _ = run_chain(inp, [EffectInstance(get_effect(name), j, theta)])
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
    sig = _one(inp, "coulomb_viscous", j, {"F_c": 2.0, "b": 0.5})  # v_c at its default SIGN_VELOCITY
    np.testing.assert_allclose(sig.tau_j_meas[0, :, j], tau_j[:, j] - 2.0 * s - 0.5 * inp.qd[:, j], rtol=1e-12)
    sig = _one(inp, "coulomb_viscous", j, {"F_c": 2.0, "b": 0.5, "v_c": 0.1})  # a fitted sign width
    np.testing.assert_allclose(sig.tau_j_meas[0, :, j],
                               tau_j[:, j] - 2.0 * np.tanh(inp.qd[:, j] / 0.1) - 0.5 * inp.qd[:, j], rtol=1e-12)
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



def _view(inp, measured, nominal, channels):
    res = {ch: measured.outputs()[ch][0] - nominal.outputs()[ch][0] for ch in channels}
    return ResidualView(inp, nominal, res, {ch: np.ones(inp.D) for ch in channels}, np.ones(inp.T, dtype=bool))


def test_signatures(params, rng):
    """The signature tests (``sysid.signatures.signature(name, view, joint)``) on residuals of one added effect."""
    inp = make_inputs(params, rng)
    nominal, _ = run_chain(inp, [])
    j = 3
    # Coulomb + viscous friction: corr(r, sign(qd)) of r = -F_c sgn(qd) - b qd
    view = _view(inp, _one(inp, "coulomb_viscous", j, {"F_c": 2.0, "b": 0.5}), nominal, ("tau_j",))
    ev = signature("coulomb_viscous", view, j)
    qd = inp.qd[:, j]
    want = np.corrcoef(-2.0 * np.tanh(qd / SIGN_VELOCITY) - 0.5 * qd, np.sign(qd))[0, 1]
    assert ev.statistic == "corr(r, sign(qd))" and ev.value == pytest.approx(want, abs=1e-9) and want < -0.5
    assert NAMES[j] in ev.text and ev.plot["kind"] == "binned"
    # tendon stiffness s = 2: the encoder residual is (1/s - 1) x the nominal compliance times tau_m[t-1]
    view = _view(inp, _one(inp, "tendon_stiffness", j, [2.0]), nominal, ("enc_err",))
    ev = signature("tendon_stiffness", view, j)
    assert ev.value == pytest.approx(1.0 / 2.0 - 1.0, rel=1e-6)
    # a channel the view lacks, an effect without a signature: None
    assert signature("coulomb_viscous", _view(inp, nominal, nominal, ("enc_err",)), j) is None
    assert signature("no_such_effect", view, j) is None
