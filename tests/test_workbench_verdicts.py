"""The identification loop's verdict on independent plant logs (tests/independent_plant.py).

Three cases a user meets on a real robot: nothing missing (the verdict must be "done", also with
coloured sensor noise), an effect the library does not have (the verdict must say "unexplained" and
name the joint and what the residual depends on, instead of forcing a library effect onto it).
"""

from __future__ import annotations

import pytest

from independent_plant import make_plant_log


def _loop(params, effects, seed=0, seconds=10.0, noise="coloured"):
    from legged_tendon.sysid.data import ReplayConfig
    from legged_tendon.sysid.replay import ActuatorBackend
    from legged_tendon.sysid.workflow import run_loop

    log, _ = make_plant_log(effects, seconds=seconds, seed=seed, noise=noise)
    model = ActuatorBackend(params, (), ReplayConfig()).model(log)
    return run_loop(model, max_rounds=3)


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
