"""Compare: fit %, per-phase and per-split tables, the backend protocol (how a Newton backend plugs
in), the bound check; and the statistics the diagnosis relies on."""

from __future__ import annotations

import math

import numpy as np
import pytest

from legged_tendon.assets.robot_params import load_robot_params
from legged_tendon.measurements import Log
from legged_tendon.sysid.compare import compare
from legged_tendon.sysid.excitation import ExcitationConfig
from legged_tendon.sysid.generate import GeneratorConfig, generate
from legged_tendon.sysid.metrics import (
    benjamini_hochberg,
    fit_percent,
    holm,
    holm_adjusted,
    information_criteria,
    ljung_box,
    max_cross_correlation,
)
from legged_tendon.sysid.phases import phase_labels
from legged_tendon.sysid.replay import ActuatorBackend, Backend, Prediction


def test_fit_percent_formula():
    y = np.array([1.0, 2.0, 3.0, 4.0])
    assert fit_percent(y, y) == 100.0
    assert fit_percent(y, np.full(4, 2.5)) == 0.0
    assert fit_percent(y, y + 1.0) == pytest.approx(100 * (1 - 2 / math.sqrt(5)))
    assert math.isnan(fit_percent(np.ones(3), np.zeros(3)))
    # constant up to float rounding (a channel derived from constant signals): undefined, not -1e13 %
    flat = 0.1 + np.array([0.0, 1.0, 0.0, 1.0]) * np.spacing(0.1)
    assert math.isnan(fit_percent(flat, flat + 1e-3))
    assert fit_percent(100.0 + 1e-6 * y, 100.0 + 1e-6 * y) == 100.0  # small variation on a large level is fine
    # stacked columns are centred per column
    Y = np.stack([y, 10 + y], axis=1)
    assert fit_percent(Y, np.stack([np.full(4, 2.5), np.full(4, 12.5)], axis=1)) == 0.0
    assert fit_percent(Y, Y + 1.0) == pytest.approx(100 * (1 - 2 / math.sqrt(5)))


def test_phase_labels():
    dt = 0.1
    contact = np.array([[1, 1]] * 6 + [[0, 0]] * 4 + [[1, 0]] * 6)
    vz = np.array([0, 0, 0, 0.5, 0.6, 0.7, 0, 0, 0, 0, -1, 0, 0, 0, 0, 0], dtype=float)
    lab = phase_labels(contact.astype(float), vz, dt, window=0.3, v_up=0.2)
    assert lab.tolist() == ["stance"] * 3 + ["take-off"] * 3 + ["flight"] * 4 + ["landing"] * 3 + ["stance"] * 3
    assert phase_labels(None, np.zeros(5), dt).tolist() == ["all"] * 5


@pytest.fixture(scope="module")
def log(params):
    return generate(params, load_robot_params(), [], GeneratorConfig(excitation=ExcitationConfig(duration=4.0), seed=6))


def test_compare_nominal_data(params, log):
    res = compare(log, ActuatorBackend(params))
    for ch in ("tau_m", "tau_j", "enc_err"):
        for split in ("train", "held"):
            assert res.fit(ch, split=split) > 95.0
    assert {c["name"] for c in res.checks} == {"tau_m_bound", "tau_j_safe"}
    assert all(c["max_abs_diff"] == 0.0 for c in res.checks)
    assert "tau_m" in res.format_text() and "left_knee_pitch" in res.format_text(per_joint=True)
    with pytest.raises(KeyError):
        res.fit("tau_m", phase="flight")


def test_compare_per_phase(params, log):
    T = log.num_samples
    contact = np.ones((T, 2))
    contact[1000:1300] = 0.0
    vz = np.zeros((T, 3))
    vz[900:1000, 2] = 1.0
    jumped = log.with_channels({"contact": contact, "base_lin_vel": vz})
    res = compare(jumped, ActuatorBackend(params))
    phases = {r["phase"] for r in res.rows}
    assert phases == {"all", "stance", "take-off", "flight", "landing"}
    n_flight = next(r["n"] for r in res.rows if r["phase"] == "flight" and r["split"] == "train" and r["joint"] == "all")
    i = np.arange(1000, 1300)
    assert n_flight == int(np.sum((i // 125) % 3 != 2))  # 0.25 s blocks at 500 Hz, every third held out


class ConstantBackend:
    """A stand-in for another backend (e.g. Newton multiple shooting): predicts q as its mean."""

    name = "constant"

    def predict(self, log: Log) -> Prediction:
        q = log["q"]
        T = q.shape[0]
        train = np.arange(T) % 2 == 0
        return Prediction(self.name, tuple(log.joint_names), {"q": q}, {"q": np.repeat(q.mean(0, keepdims=True), T, 0)},
                          {"train": train, "held": ~train}, np.full(T, "all", dtype=object), {"q": "rad"})


def test_other_backends_plug_in(params, log):
    be = ConstantBackend()
    assert isinstance(be, Backend) and isinstance(ActuatorBackend(params), Backend)
    res = compare(log, be)
    assert res.fit("q", split="train") == pytest.approx(0.0, abs=2.0)
    assert res.fit("q", "left_knee_pitch", split="held") < 5.0


def test_ljung_box():
    rng = np.random.default_rng(0)
    white = rng.standard_normal(4000)
    ar = np.zeros(4000)
    for t in range(1, 4000):
        ar[t] = 0.5 * ar[t - 1] + white[t]
    assert ljung_box(white, 20)[1] > 0.01
    assert ljung_box(ar, 20)[1] < 1e-10
    x = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0])  # lag-1 autocorrelation -5/6, lag 2: +4/6
    q, _ = ljung_box(x, 2)
    assert q == pytest.approx(6 * 8 * ((5 / 6) ** 2 / 5 + (4 / 6) ** 2 / 4))


def test_cross_correlation_finds_the_lag():
    rng = np.random.default_rng(1)
    u = rng.standard_normal(3000)
    r = np.concatenate([np.zeros(4), u[:-4]]) + 0.1 * rng.standard_normal(3000)
    rho, lag = max_cross_correlation(r, u, 10)
    assert lag == 4 and rho > 0.9


def test_multiple_testing():
    p = np.array([0.001, 0.01, 0.02, 0.5])
    assert holm(p, 0.05).tolist() == [True, True, True, False]
    assert holm(np.array([0.02, 0.01, 0.06]), 0.05).tolist() == [True, True, False]
    assert holm(np.array([0.004, 0.03, 0.04]), 0.05).tolist() == [True, False, False]  # step-down stops
    np.testing.assert_allclose(holm_adjusted(p), [0.004, 0.03, 0.04, 0.5])
    assert benjamini_hochberg(np.array([0.01, 0.04, 0.03, 0.2]), 0.05).tolist() == [True, False, False, False]
    assert benjamini_hochberg(np.array([0.01, 0.02, 0.03, 0.2]), 0.05).tolist() == [True, True, True, False]


def test_information_criteria():
    aic, bic = information_criteria(200.0, 100, 3)
    assert aic == pytest.approx(100 * math.log(2.0) + 6)
    assert bic == pytest.approx(100 * math.log(2.0) + 3 * math.log(100))
    with pytest.raises(ValueError):
        information_criteria(0.0, 10, 1)
