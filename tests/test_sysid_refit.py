"""Refit: estimates and intervals against closed-form least squares, warnings, fallback, the input-
error bound, the acceptance rule and the loop."""

from __future__ import annotations

import numpy as np
import pytest

from legged_tendon.assets.robot_params import load_robot_params
from legged_tendon.actuator.effects import EffectInstance, get_effect
from legged_tendon.sysid.excitation import ExcitationConfig
from legged_tendon.sysid.generate import GeneratorConfig, HiddenEffect, generate
from legged_tendon.sysid.refit import newey_west, refit
from legged_tendon.sysid.replay import ActuatorBackend
from legged_tendon.sysid.workflow import LadderStep, accepts, fit_effect, run_loop

J = 4  # left ankle


@pytest.fixture(scope="module")
def robot():
    return load_robot_params()


def _model(params, robot, hidden, seed=3, duration=6.0):
    cfg = GeneratorConfig(excitation=ExcitationConfig(duration=duration), seed=seed)
    log = generate(params, robot, hidden, cfg)
    return log, ActuatorBackend(params).model(log)


@pytest.fixture(scope="module")
def null_model(params, robot):
    return _model(params, robot, [])[1]


def test_linear_effect_matches_closed_form_least_squares(params, robot):
    truth = {"scale": 0.08, "offset": -1.2}
    _, model = _model(params, robot, [HiddenEffect("sensor_offset_scale", "left_ankle_pitch", truth)])
    eff = get_effect("sensor_offset_scale")
    fit = refit(model, [EffectInstance(eff, J, eff.null())], loss="linear", ci="iid", eiv=0)
    # the same regression written out: y = (1 + s) tau + o on the training split of that column
    d = model.data
    y = d.measured["tau_j"][d.train, J]
    tau = model.outputs()["tau_j"][d.train, J]
    X = np.stack([tau, np.ones_like(tau)], axis=1)
    coef, *_ = np.linalg.lstsq(X, y - tau, rcond=None)
    resid = y - tau - X @ coef
    s2 = resid @ resid / (y.size - 2)
    se = np.sqrt(np.diag(s2 * np.linalg.inv(X.T @ X)))
    s_est, o_est = fit.estimate("sensor_offset_scale@left_ankle_pitch", "scale"), fit.estimate(
        "sensor_offset_scale@left_ankle_pitch", "offset")
    assert s_est.value == pytest.approx(coef[0], abs=1e-6)
    assert o_est.value == pytest.approx(coef[1], abs=1e-5)
    # weighted RSS includes every column: the other columns add to the residual variance, so compare
    # the standard errors loosely
    assert s_est.stderr == pytest.approx(se[0], rel=0.15)
    assert o_est.stderr == pytest.approx(se[1], rel=0.15)
    assert s_est.contains(0.08) and o_est.contains(-1.2)
    assert s_est.eiv_bias == 0.0  # sensor reading does not depend on the estimated joint states


def test_robust_loss_resists_outliers(params, robot):
    truth = {"F_c": 2.0, "b": 0.5}
    _, model = _model(params, robot, [HiddenEffect("coulomb_viscous", "left_hip_pitch", truth)])
    d = model.data
    rng = np.random.default_rng(1)
    # gross one-sided outliers while the joint moves forward: they bias a plain least-squares F_c upwards
    idx = rng.choice(np.flatnonzero(d.train & (d.inputs.qd[:, 0] > 0.1)), 40, replace=False)
    d.measured["tau_j"][idx, 0] -= 80.0
    eff = get_effect("coulomb_viscous")
    robust = refit(model, [EffectInstance(eff, 0, eff.null())], eiv=0)
    plain = refit(model, [EffectInstance(eff, 0, eff.null())], loss="linear", eiv=0)
    err = lambda f: abs(f.estimate("coulomb_viscous@left_hip_pitch", "F_c").value - 2.0)
    assert err(robust) < 0.2 * err(plain)
    # the robust fit's intervals are those of its own cost (M-estimate): centred on the estimate, and the cost
    # check along them agrees with the quadratic prediction (no likelihood-ratio switch)
    for name in ("F_c", "b"):
        e = robust.estimate("coulomb_viscous@left_hip_pitch", name)
        lo, hi = e.value - e.ci[0], e.ci[1] - e.value
        assert 0.5 < lo / hi < 2.0, (name, e.ci, e.value)
        assert "likelihood ratio" not in e.ci_method


@pytest.mark.parametrize("loss", ["linear", "soft_l1", "huber", "cauchy"])
def test_loss_weights_are_the_derivatives_of_the_loss_cost(loss):
    """psi = (1/2) d cost / dr and w = (1/2) d^2 cost / dr^2 per residual (the M-estimate's score and
    curvature), by central differences of loss_cost on random residuals (huber: away from its kink;
    cauchy: w clipped at 0 where the cost is concave)."""
    from legged_tendon.sysid.refit import F_SCALE, loss_cost, loss_weights

    rng = np.random.default_rng(0)
    r = np.concatenate([rng.normal(0, 2.0, 200), rng.normal(0, 20.0, 50), [0.0, 1e-3, -7.5]])
    if loss == "huber":
        r = r[np.abs(np.abs(r) - F_SCALE) > 1e-2]
    h = 1e-4
    c = lambda x: np.array([loss_cost(np.array([v]), loss) for v in x])
    d1 = (c(r + h) - c(r - h)) / (2 * h)
    d2 = (c(r + h) - 2 * c(r) + c(r - h)) / h**2
    psi, w = loss_weights(r, loss)
    np.testing.assert_allclose(2 * psi, d1, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(2 * w, np.maximum(d2, 0.0) if loss == "cauchy" else d2, rtol=1e-4, atol=1e-4)
    assert loss_cost(r, loss) == pytest.approx(c(r).sum())
    with pytest.raises(ValueError, match="loss"):
        loss_weights(r, "l1")


def test_bound_and_identifiability_warnings(null_model):
    c = get_effect("coulomb_viscous")
    fit = refit(null_model, [EffectInstance(c, 0, {"F_c": 0.5, "b": 0.1})], eiv=0)
    assert any("at its lower physical bound" in w for w in fit.warnings), fit.warnings
    st = get_effect("stribeck")
    both = refit(null_model, [EffectInstance(c, 3, {"F_c": 1.0, "b": 0.2}),
                              EffectInstance(st, 3, {"F_c": 1.0, "dF": 0.5, "v_s": 0.2, "b": 0.2})], eiv=0)
    text = " ".join(both.warnings)
    assert "unidentifiable direction" in text or "strongly correlated" in text, both.warnings


def test_nonsmooth_effect_uses_the_derivative_free_fallback(params, robot):
    _, model = _model(params, robot, [HiddenEffect("current_saturation", "left_knee_pitch", {"rho": 0.6})])
    fit = fit_effect(model, "current_saturation", "left_knee_pitch")
    assert "Nelder-Mead" in fit.method
    assert fit.estimate("current_saturation@left_knee_pitch", "rho").contains(0.6)


def test_input_error_bound_widens_velocity_dependent_effects(params, robot):
    _, model = _model(params, robot, [HiddenEffect("coulomb_viscous", "left_hip_pitch", {"F_c": 2.0, "b": 0.5})])
    eff = get_effect("coulomb_viscous")
    plain = refit(model, [EffectInstance(eff, 0, {"F_c": 1.0, "b": 0.1})], eiv=0)
    wide = refit(model, [EffectInstance(eff, 0, {"F_c": 1.0, "b": 0.1})], eiv=2)
    for name in ("F_c", "b"):
        p, w = plain.estimate("coulomb_viscous@left_hip_pitch", name), wide.estimate("coulomb_viscous@left_hip_pitch", name)
        assert w.value == pytest.approx(p.value)
        assert w.eiv_bias > 0
        assert w.ci[1] - w.ci[0] == pytest.approx(p.ci[1] - p.ci[0] + 2 * w.eiv_bias, rel=1e-9)


def test_newey_west_reduces_to_outer_product_without_lags():
    rng = np.random.default_rng(0)
    n, cols, P = 50, 2, 3
    J = rng.standard_normal((cols * n, P))
    r = rng.standard_normal(cols * n)
    g = (J * r[:, None]).reshape(cols, n, P).sum(axis=0)
    np.testing.assert_allclose(newey_west(J, r, n, lags=0), g.T @ g)
    S1 = newey_west(J, r, n, lags=1)
    G = g[1:].T @ g[:-1]
    np.testing.assert_allclose(S1, g.T @ g + 0.5 * (G + G.T))


def _step(k, rss_held):
    return LadderStep("x", (), k, 0.0, rss_held, 1, 1, {}, 0.0, 0.0)


def test_acceptance_needs_held_out_improvement_per_parameter():
    cur = _step(2, 1000.0)
    assert accepts(_step(4, 995.0), cur)
    assert not accepts(_step(4, 996.5), cur)
    assert not accepts(_step(4, 1001.0), cur)


def test_loop_adds_both_hidden_effects_then_stops(params, robot):
    hidden = [HiddenEffect("delay", "right_ankle_pitch", {"d": 0.008}),
              HiddenEffect("coulomb_viscous", "left_knee_pitch", {"F_c": 2.0, "b": 0.4})]
    log, model = _model(params, robot, hidden, seed=5)
    res = run_loop(model, max_effects=3)
    got = {(i.name, log.joint_names[i.joint]) for i in res.model.instances}
    assert got == {("delay", "right_ankle_pitch"), ("coulomb_viscous", "left_knee_pitch")}
    assert res.stop_reason == "no significant candidate effect left"
    acc = res.accepted
    assert [s.held_rms for s in acc] == sorted([s.held_rms for s in acc], reverse=True)
    assert all(s.d_aic < 0 and s.d_bic < 0 for s in acc[1:])
    assert acc[-1].held_rms < 1.1
    assert res.final.fit("tau_j", "left_knee_pitch") > res.initial.fit("tau_j", "left_knee_pitch")


def test_loop_on_nominal_data_adds_nothing(null_model):
    res = run_loop(null_model, max_effects=2)
    assert res.model.instances == ()
    assert len(res.ladder) == 1 and res.stop_reason == "no significant candidate effect left"


def test_bad_arguments(null_model):
    eff = get_effect("delay")
    with pytest.raises(ValueError, match="loss"):
        refit(null_model, [EffectInstance(eff, 0, eff.null())], loss="l2")
    with pytest.raises(ValueError, match="ci"):
        refit(null_model, [EffectInstance(eff, 0, eff.null())], ci="boot")
    with pytest.raises(ValueError, match="no effect instances"):
        refit(null_model, [])
