"""The identification loop's verdict on independent plant logs (tests/independent_plant.py).

Three cases a user meets on a real robot: nothing missing (the verdict must be "done", also with
coloured sensor noise), an effect the library does not have (the verdict must say "unexplained" and
name the joint and what the residual depends on, instead of forcing a library effect onto it).
"""

from __future__ import annotations

import pytest

from independent_plant import make_plant_log


def _loop(params, effects, seed=0, seconds=10.0, noise="coloured", max_rounds=3):
    from legged_tendon.sysid.data import ReplayConfig
    from legged_tendon.sysid.replay import ActuatorBackend
    from legged_tendon.sysid.workflow import run_loop

    log, _ = make_plant_log(effects, seconds=seconds, seed=seed, noise=noise)
    model = ActuatorBackend(params, (), ReplayConfig()).model(log)
    return run_loop(model, max_rounds=max_rounds)


def test_nominal_plant_with_coloured_noise_is_done(params):
    res = _loop(params, [], seed=3)
    accepted = [s.label for s in res.ladder[1:] if s.accepted]
    assert res.verdict.status == "done", res.verdict.text
    assert accepted == [], accepted


def test_effect_outside_the_library_is_named_not_forced(params):
    """A torque drift that grows with time (no library effect depends on time) at the right knee."""
    res = _loop(params, [{"name": "drift", "joint": "right_knee_pitch", "rate": 0.3}], seed=1)
    assert res.verdict.status == "unexplained", res.verdict.text
    where = {(f.joint, f.key) for f in res.verdict.unexplained}
    assert ("right_knee_pitch", "time") in where, [f.text for f in res.verdict.unexplained]
    assert "right_knee_pitch" in res.verdict.text and "time" in res.verdict.text, res.verdict.text
    accepted = [s.label for s in res.ladder[1:] if s.accepted]
    assert not any(lab.endswith("@right_knee_pitch") for lab in accepted), accepted


def test_joint_angle_periodic_torque_is_reported_with_its_period(params):
    """A torque periodic in the joint angle (period 0.7 rad): no library effect has that shape."""
    joint = "left_hip_pitch"
    res = _loop(params, [{"name": "joint_periodic", "joint": joint, "amplitude": 1.0, "period": 0.7}], seed=2)
    assert res.verdict.status == "unexplained", res.verdict.text
    found = [f for f in res.verdict.unexplained if f.joint == joint and f.key == "joint_angle_harmonic"]
    assert found, [f.text for f in res.verdict.unexplained]
    period = float(found[0].detail.split()[1])
    assert period == pytest.approx(0.7, rel=0.08), found[0].detail
    assert 0.5 < found[0].amplitude < 1.0, found[0].amplitude   # a 1 N*m sine has an RMS of 0.71 N*m


def test_joint_encoder_scale_is_named_not_a_coupling_error(params):
    """A 2 % scale error of the left knee's joint encoder: the library's joint_encoder_scale, alone (no
    coupling error plus a compensating sensor scale), with the truth inside its interval."""
    res = _loop(params, [{"name": "encoder_scale", "joint": "left_knee_pitch", "s": 0.02}], seed=4)
    accepted = [s.label for s in res.ladder[1:] if s.accepted]
    assert accepted == ["+ joint_encoder_scale@left_knee_pitch"], accepted
    assert res.verdict.status == "done", res.verdict.text
    est = res.fit.estimate("joint_encoder_scale@left_knee_pitch", "s")
    assert est.ci[0] <= 0.02 <= est.ci[1], est


def test_a_command_delay_is_a_delay_not_a_motor_lag(params):
    """4 ms of latency on one coupled motor (the left ankle's): the library's delay, fitted to 4 ms (its cost has a
    local minimum in every sample interval, so a gradient from d = 0 stops at 1.3 ms and a first-order lag wins)."""
    res = _loop(params, [{"name": "delay", "joint": "left_ankle_pitch", "d": 0.004}], seed=0)
    accepted = [s.label for s in res.ladder[1:] if s.accepted]
    assert accepted == ["+ delay@left_ankle_pitch"], accepted
    assert res.verdict.status == "done", res.verdict.text
    est = res.fit.estimate("delay@left_ankle_pitch", "d")
    assert est.ci[0] <= 0.004 <= est.ci[1] and abs(est.value - 0.004) < 2e-4, est


def test_a_latency_of_every_motor_is_fitted_on_every_motor(params):
    """The same 4 ms on all ten motors: on the tendon-coupled pitch motors a delay of one motor alone makes the
    joint torques worse, so only the effect on every motor at once explains the log."""
    from legged_tendon.sysid.data import ReplayConfig
    from legged_tendon.sysid.replay import ActuatorBackend
    from legged_tendon.sysid.workflow import run_loop

    log, _ = make_plant_log([], seconds=10.0, seed=4, command_delay=0.004)
    res = run_loop(ActuatorBackend(params, (), ReplayConfig()).model(log), max_rounds=3)
    accepted = [s.label for s in res.ladder[1:] if s.accepted]
    assert accepted == ["+ delay@every motor"], accepted
    assert res.verdict.status == "done", res.verdict.text
    assert sorted(i.joint for i in res.model.instances) == list(range(10))
    for name in log.joint_names:
        est = res.fit.estimate(f"delay@{name}", "d")
        assert est.ci[0] <= 0.004 <= est.ci[1], est


def test_cogging_at_the_shaft_is_found_with_the_current_sensor_blind_to_it(params):
    """The stand's cogging is a torque of the magnets at the knee motor's shaft: the joint torques carry it, the
    current sensor (tau_m) does not. The library's cogging (a motor effect the current does not carry) is found
    with n = 6 and both amplitudes inside their intervals, and nothing else is added."""
    res = _loop(params, [{"name": "cogging", "joint": "left_knee_pitch", "amplitude": 0.8, "n": 6, "phase": 0.0}])
    accepted = [s.label for s in res.ladder[1:] if s.accepted]
    assert accepted == ["+ cogging@left_knee_pitch"], accepted
    assert res.verdict.status == "done", res.verdict.text
    assert res.fit.estimate("cogging@left_knee_pitch", "n").value == 6
    assert res.fit.estimate("cogging@left_knee_pitch", "a_s").contains(0.8)
    assert res.fit.estimate("cogging@left_knee_pitch", "a_c").contains(0.0)


def test_thermal_loss_is_found_as_thermal_derating(params):
    """The stand's winding heats (time constant 5 s) and its torque per ampere falls; the driver keeps the current.
    The library's thermal derating is found, its parameters within 5 % and 10 % (measured: 2.07e-3 and 5.34 s;
    the intervals, 3 % wide, hold the noise, not the differences between the stand's heat model and the
    library's, so they are not asked to cover the truth here)."""
    res = _loop(params, [{"name": "thermal", "joint": "right_hip_pitch", "alpha": 0.002, "tau": 5.0}], seed=1)
    accepted = [s.label for s in res.ladder[1:] if s.accepted]
    assert accepted == ["+ thermal_derating@right_hip_pitch"], accepted
    assert res.verdict.status == "done", res.verdict.text
    assert res.fit.estimate("thermal_derating@right_hip_pitch", "alpha").value == pytest.approx(0.002, rel=0.05)
    assert res.fit.estimate("thermal_derating@right_hip_pitch", "T_th").value == pytest.approx(5.0, rel=0.1)


def test_every_motor_keeps_only_the_motors_that_have_the_effect(params):
    """Delays on two motors only (4 ms and 6 ms): the every-motor candidate is tried (two joints significant),
    and after its fit only the two delayed motors are kept (the others are not away from d = 0), named so."""
    res = _loop(params, [{"name": "delay", "joint": "left_hip_roll", "d": 0.004},
                         {"name": "delay", "joint": "right_hip_yaw", "d": 0.006}], seed=8)
    accepted = [s.label for s in res.ladder[1:] if s.accepted]
    assert accepted == ["+ delay@left_hip_roll,right_hip_yaw"], accepted
    assert sorted(i.label(res.model.data.joint_names) for i in res.model.instances) == [
        "delay@left_hip_roll", "delay@right_hip_yaw"]
    for joint, d in (("left_hip_roll", 0.004), ("right_hip_yaw", 0.006)):
        assert res.fit.estimate(f"delay@{joint}", "d").value == pytest.approx(d, abs=2e-4)


def test_a_tie_on_one_joint_is_set_aside_and_the_loop_goes_on(params):
    """A cogging ripple on a hip roll motor that turns less than one ripple period looks like a joint spring
    there: neither is added and the verdict names both, while the friction at the left knee is still found;
    nothing is added on the hip roll's columns (no stand-in for the unresolved explanation)."""
    res = _loop(params, [{"name": "cogging", "joint": "right_hip_roll", "amplitude": 0.8, "n": 6, "phase": 0.0},
                         {"name": "coulomb_viscous", "joint": "left_knee_pitch", "F_c": 2.5, "b": 0.4}], seed=2)
    assert res.verdict.status == "ambiguous", res.verdict.text
    pair = {lab[2:] for a in res.verdict.ambiguities for lab in a.labels}
    assert {"cogging@right_hip_roll", "joint_spring@right_hip_roll"} <= pair, res.verdict.text
    labels = [i.label(res.model.data.joint_names) for i in res.model.instances]
    assert "coulomb_viscous@left_knee_pitch" in labels, res.verdict.text
    assert not any(lab.endswith("@right_hip_roll") for lab in labels), labels


def test_candidates_are_told_apart_on_their_own_columns(params):
    """A joint-encoder scale at the left hip next to a friction and a thermal loss elsewhere (white noise):
    the encoder scale and a coupling error tie within 2 % of the whole log's remaining RSS (the other effects'
    share), but not on the columns they change; all three effects are found."""
    res = _loop(params, [{"name": "coulomb_viscous", "joint": "right_knee_pitch"},
                         {"name": "thermal", "joint": "left_knee_pitch"},
                         {"name": "encoder_scale", "joint": "left_hip_pitch"}], seed=5, seconds=12.0, noise="white",
                max_rounds=None)
    labels = sorted(i.label(res.model.data.joint_names) for i in res.model.instances)
    assert labels == ["coulomb_viscous@right_knee_pitch", "joint_encoder_scale@left_hip_pitch",
                      "thermal_derating@left_knee_pitch"], res.verdict.text
    assert res.verdict.status == "done", res.verdict.text
