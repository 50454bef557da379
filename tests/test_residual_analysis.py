"""The library-free residual analysis (sysid.residual_analysis): a dependence written into a log by hand
is found with its regressor, period and size; two quantities that move together are both named; noise
alone is no finding."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROBOT_TOML

from legged_tendon.assets.robot_params import load_robot_params
from legged_tendon.sysid.data import ReplayConfig
from legged_tendon.sysid.excitation import ExcitationConfig
from legged_tendon.sysid.generate import GeneratorConfig, generate
from legged_tendon.sysid.replay import ActuatorBackend
from legged_tendon.sysid.residual_analysis import Finding, _rivals, analyse

KNEE = "left_knee_pitch"


@pytest.fixture(scope="module")
def log(params):
    cfg = GeneratorConfig(excitation=ExcitationConfig(duration=6.0, rate_hz=500.0), seed=7)
    return generate(params, load_robot_params(ROBOT_TOML), [], cfg)


def _analyse(params, log, extra):
    """analyse() on the log with ``extra`` (T,) added to the knee's joint torque."""
    j = log.joint_names.index(KNEE)
    tj = log["tau_j"].copy()
    tj[:, j] += extra
    model = ActuatorBackend(params, (), ReplayConfig()).model(log.with_channels({"tau_j": tj}))
    return analyse(model), j


def test_a_torque_periodic_in_the_motor_angle_is_found_with_its_harmonic(params, log):
    j = log.joint_names.index(KNEE)
    M = params.joints_per_leg
    A = params.torque_map()
    theta = log["q"][:, :M] @ A[:, j]  # the knee motor's angle, rigid tendons: (A^T q)_knee
    extra = 0.6 * np.sin(6.0 * theta + 0.4)
    a, j = _analyse(params, log, extra)
    best = a.best("tau_j", j)
    assert best.key == "motor_angle" and best.detail == "6 per revolution", best.text
    held = ActuatorBackend(params, (), ReplayConfig()).model(log).data.held
    assert best.amplitude == pytest.approx(np.std(extra[held]), rel=0.1)  # its size on the held-out samples
    assert best.explained > 0.5 and best in a.findings
    assert best.text.startswith(f"tau_j residual of {KNEE} is periodic in the motor angle of {KNEE}, 6 per revolution")


def test_a_drift_under_steady_excitation_names_time_and_heat_with_what_separates_them(params):
    """The independent stand's multisine heats every motor at a steady rate: its heat and the time rise together,
    so a drift in time is named with the heat as an equal explanation (and how to tell them apart)."""
    from independent_plant import make_plant_log
    plant, _ = make_plant_log([{"name": "drift", "joint": "right_knee_pitch", "rate": 0.3}], seconds=10.0, seed=1)
    a = analyse(ActuatorBackend(params, (), ReplayConfig()).model(plant))
    j = plant.joint_names.index("right_knee_pitch")
    best = a.best("tau_j", j)
    assert best.key in ("time", "heat") and best.explained > 0.5, best.text
    other = "heat" if best.key == "time" else "time"
    (rival,) = [r for r in best.rivals if other in r[0]]
    assert rival[1] > best.explained - 0.05
    assert "a pause with the motor unloaded (time passes, no heat) tells them apart" in best.text


def test_a_drift_is_told_from_heat_where_the_excitation_separates_them(params, log):
    """The generator's excitation heats the knee unevenly: a drift written in time is the time alone."""
    t = log.time - log.time[0]
    a, j = _analyse(params, log, 0.2 * t)
    best = a.best("tau_j", j)
    assert best.key == "time" and best.explained > 0.4, best.text
    assert best.rivals == (), best.text


def test_noise_alone_is_no_finding_on_the_column(params, log):
    rng = np.random.default_rng(0)
    a, j = _analyse(params, log, 0.05 * rng.standard_normal(log.num_samples))
    assert not [f for f in a.findings if f.col == j and f.channel == "tau_j"], a.format_text()
    assert a.best("tau_j", j).explained < 0.1


def _f(key, share, regressor=None):
    return Finding("tau_j", KNEE, 3, regressor or key, key, "", share, 1.0)


def test_rivals_are_other_quantities_within_the_tie_margin():
    rows = [_f("time", 0.90), _f("heat", 0.89), _f("q", 0.885), _f("joint_angle_harmonic", 0.884), _f("qd", 0.80)]
    got = _rivals(rows)
    assert [r[0] for r in got] == ["heat", "q"]  # the harmonic is the joint angle again; qd is 10 points down
    assert got[0][2].startswith("a pause with the motor unloaded") and got[1][2].startswith("an excitation that")
    assert _rivals([_f("q", 0.5), _f("joint_angle_harmonic", 0.5)]) == ()
    assert _rivals([_f("time", 0.2), _f("heat", 0.185)]) != () and _rivals([_f("time", 0.2), _f("heat", 0.17)]) == ()


@pytest.mark.parametrize("step, counted", [(0.02, True), (1.6, False)])
def test_structure_below_the_sensors_rounding_noise_is_not_counted(params, log, step, counted):
    """A 0.6 N*m ripple in a joint-torque column logged on a lattice of ``step`` N*m: with a fine lattice it is a
    finding; when its size (0.42 N*m std) is below the rounding noise (step / sqrt 12 = 0.46 N*m) it is listed
    apart and not counted as something left to explain."""
    j = log.joint_names.index(KNEE)
    A = params.torque_map()
    theta = log["q"][:, : params.joints_per_leg] @ A[:, j]
    tj = log["tau_j"].copy()
    tj[:, j] = step * np.round((tj[:, j] + 0.6 * np.sin(6.0 * theta + 0.4)) / step)
    model = ActuatorBackend(params, (), ReplayConfig()).model(log.with_channels({"tau_j": tj}))
    assert model.data.resolution["tau_j"][j] == pytest.approx(step / np.sqrt(12.0), rel=1e-6)
    assert np.all(model.data.resolution["tau_j"][np.arange(log.num_joints) != j] < 0.01)  # unquantised columns: 0
    a = analyse(model)
    best = a.best("tau_j", j)
    assert best.key == "motor_angle" and best.explained >= a.min_share, best.text
    assert (best in a.findings) is counted and (best in a.below_resolution) is not counted
    if not counted:
        assert "below the sensor's rounding noise" in a.format_text()
