"""Whole-robot compare in Newton by k-step multiple shooting (``sysid.newton.backend``), on the CPU.

The log is made by the simulator itself: 3 s (150 samples at 50 Hz) of the biped_jump env under a
scripted crouch, recorded by ``rl.rollout.record`` with every motor at strength 0.9 (the "true"
parameter). One replay of 6 candidates x 15 windows (k = 10) = 90 Newton worlds is shared by the
tests; a second backend reuses its simulator (same world count) to replay with the wrong command
timing. Expected numbers are written out here, never taken from the code under test.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import warp as wp

from legged_tendon.actuator.effects import EffectInstance, get_effect
from legged_tendon.actuator.numpy_chain import chain_step
from legged_tendon.actuator.spec import ActuatorSpec, ChainUse
from legged_tendon.envs.base.setup import RobotSetup
from legged_tendon.measurements import BIPED_JOINT_NAMES, Log, LogError
from legged_tendon.sysid.compare import compare, compare_prediction
from legged_tendon.sysid.newton.backend import (
    NewtonBackend,
    ShootingConfig,
    compare_whole_robot,
    evaluate_candidates,
    quat_to_rpy,
    replay_spec,
    task_setup,
)
from legged_tendon.sysid.newton.candidates import candidate_grid, candidate_spec, normalise_candidate
from legged_tendon.sysid.phases import PHASES

pytestmark = pytest.mark.slow

SECONDS, RATE, TRUE_STRENGTH = 3.0, 50.0, 0.9
K = 10
# strength grid with the truth inside (index 2), then two wrong models at the true strength: lambda 0.3,
# and 2 N*m Coulomb friction on every joint (the coulomb_viscous effect on each of them)
COULOMB_EVERYWHERE = {f"coulomb_viscous@{j}": {"F_c": 2.0} for j in BIPED_JOINT_NAMES}
CANDS = candidate_grid(strength=[0.7, 0.8, 0.9, 1.0]) + [{"strength": 0.9, "lam": 0.3},
                                                         {"strength": 0.9, **COULOMB_EVERYWHERE}]
TRUE = 2


@pytest.fixture(scope="module")
def log(device) -> Log:
    from legged_tendon.sysid.newton.logs import record_crouch_log

    lg = record_crouch_log(seconds=SECONDS, strength=TRUE_STRENGTH, device=device)
    assert lg.num_samples == 150 and lg.rate_hz == RATE
    return lg


@pytest.fixture(scope="module")
def cache() -> dict:
    return {}


@pytest.fixture(scope="module")
def backend(cache, device) -> NewtonBackend:
    return NewtonBackend(CANDS, ShootingConfig(k=K, device=device), engine_cache=cache)


@pytest.fixture(scope="module")
def result(backend, log):
    return backend.result(log)


def full_state(log: Log) -> np.ndarray:
    return np.hstack([log["base_pos"], log["base_quat"], log["q"]])


# ---------------------------------------------------------------------------------------- fit
def test_true_parameters_fit_near_100(backend, log, result):
    # the backend protocol: compare() picks the candidate with the lowest training cost (the truth)
    res = compare(log, backend)
    assert res.prediction.backend == f"newton(k={K})"
    for ch in ("q", "qd"):
        for split in ("train", "held"):
            assert res.fit(ch, split=split) > 99.9, (ch, split, res.fit(ch, split=split))
    joints, base = compare_whole_robot(log, backend)
    for ch in ("base_pos", "base_rpy", "base_lin_vel", "base_ang_vel"):
        assert base.fit(ch) > 99.5, (ch, base.fit(ch))
    assert base.prediction.joint_names == ("x", "y", "z")
    # every sample of this log has both feet down: one phase, tabulated per split
    assert set(result.phases) == {"stance"} and set(result.phases) <= set(PHASES)
    assert joints.fit("q", phase="stance") > 99.9
    assert result.command_timing == "end" and result.control_type == "P" and result.substeps == 4


def test_wrong_parameter_gives_clearly_lower_fit(result):
    fit = {c: compare_prediction(result.prediction(c)).fit("q") for c in range(len(CANDS))}
    for c in (0, 4, 5):  # strength 0.7; lambda 0.3 instead of 0.075; 2 N*m Coulomb friction on every joint
        assert fit[c] < 97.0 and fit[c] < fit[TRUE] - 3.0, (CANDS[c], fit[c], fit[TRUE])
    # closer strengths are better than farther ones on both sides of the truth
    assert fit[0] < fit[1] < fit[TRUE] and fit[3] < fit[TRUE]


def test_ranking_by_held_out_cost_puts_the_truth_first(log, cache, device):
    scores = evaluate_candidates(log, CANDS, ShootingConfig(k=K, device=device), engine_cache=cache)
    assert int(scores.ranking("held")[0]) == TRUE
    assert scores.best == {"strength": 0.9}
    assert scores.held_cost[TRUE] < 1e-4 < scores.held_cost.min(where=np.arange(len(CANDS)) != TRUE, initial=np.inf)
    assert "strength=0.9" in scores.format_text().splitlines()[1]


def test_predictions_after_a_gap_inside_their_window_are_dropped(log, cache, device):
    t = log.time.copy()
    t[65:] += 1.0  # a logger pause inside the window that starts at sample 60
    res = NewtonBackend([{"strength": TRUE_STRENGTH}], ShootingConfig(k=K, device=device), engine_cache=cache).result(
        log.with_channels({"time": t}))
    h = res.horizon
    assert h[61:65].tolist() == [1, 2, 3, 4] and not h[65:71].any()  # the window after the gap: out
    assert h[71:81].tolist() == list(range(1, 11))  # the next window starts after the gap: kept
    assert np.array_equal(h[:61], result_horizon(log, cache, device)[:61])
    assert not (res.splits["train"][65:71] | res.splits["held"][65:71]).any()


def test_predictions_across_a_dropout_are_dropped(log, cache, device):
    q = log["q"].copy()
    q[65, 2] = np.nan  # one lost joint reading inside the window that starts at sample 60
    res = NewtonBackend([{"strength": TRUE_STRENGTH}], ShootingConfig(k=K, device=device), engine_cache=cache).result(
        log.with_channels({"q": q}))
    h = res.horizon
    assert h[61:65].tolist() == [1, 2, 3, 4] and not h[65:71].any()
    assert h[71:81].tolist() == list(range(1, 11))
    assert all(np.isfinite(v).all() for v in res.measured.values()) and np.isfinite(res.cost("train")).all()
    assert not (res.splits["train"][65:71] | res.splits["held"][65:71]).any()


def result_horizon(log, cache, device) -> np.ndarray:
    return NewtonBackend([{"strength": TRUE_STRENGTH}], ShootingConfig(k=K, device=device), engine_cache=cache).result(
        log).horizon


def test_windows_restart_from_the_measured_state(log, result):
    starts = result.window_starts
    np.testing.assert_array_equal(starts, np.arange(0, 149, K))
    meas = full_state(log)[starts]
    # the simulator's state right after each window's reset is the measurement (float32 storage)
    for c in range(len(CANDS)):
        np.testing.assert_allclose(result.windows_q[c, :, 0], meas, atol=1e-6)
    np.testing.assert_allclose(result.windows_qd[0, :, 0],
                               np.hstack([log["base_lin_vel"], log["base_ang_vel"], log["qd"]])[starts], atol=1e-5)
    # the wrong model drifts within a window and is pulled back at every restart
    rms = result.horizon_rms("q", candidate=0)
    assert rms[0] == 0.0 and rms[1] < 0.25 * rms[K]
    assert np.all(np.diff(rms[1:]) > 0)
    # sample s_w + h is window w's prediction at horizon h = 1..k (a window start is the previous
    # window's last prediction); sample 0 is the measurement and in neither split
    np.testing.assert_array_equal(result.horizon[starts], [0] + [K] * 14)
    np.testing.assert_array_equal(result.horizon[1:K + 2], list(range(1, K + 1)) + [1])
    assert not (result.splits["train"] | result.splits["held"])[0]
    assert result.splits["held"].sum() >= 40 and result.splits["train"].sum() >= 80


def test_wrong_command_timing_lowers_the_fit(log, cache, device):
    b = NewtonBackend([{"strength": 0.9}] * len(CANDS), ShootingConfig(k=K, device=device, command_timing="start"),
                      engine_cache=cache)
    res = b.result(log)
    assert res.command_timing == "start"
    assert compare_prediction(res.prediction(0)).fit("q") < 97.0


def test_torque_mode_log_replays_tau_cmd(device):
    """A T-mode rollout (motor torques 10 sin(3 pi t) N*m on every motor, strength 0.9; the robot sags to the
    ground, which the replay must follow too) replayed from its logged tau_cmd."""
    import torch

    from legged_tendon.envs.registry import make_env
    from legged_tendon.rl.play import eval_overrides
    from legged_tendon.rl.rollout import record

    o = eval_overrides(1, nominal=True)
    o.update({"env.episode_length_s": 10.0, "control.control_type": "T", "asset.terminate_base_height": 0.0,
              "asset.terminate_tilt": 100.0})
    env, cfg = make_env("biped_jump", o, device=device, seed=0)
    env.chain.strength.fill_(TRUE_STRENGTH)
    assert np.all(wp.to_torch(env.chain.strength).cpu().numpy() == np.float32(TRUE_STRENGTH))
    amp = 10.0 / float(cfg.control.torque_scale)
    ro = record(env, lambda _obs: torch.full((1, 10), amp * float(np.sin(3 * np.pi * float(env.episode_length_buf[0])
                                                                          * env.dt))), 100)
    assert not ro.done.any()
    lg = ro.log(0, env.robot.name, env.joint_names, task="biped_jump")
    # the logged command is the torque: tau_cmd = 10 sin(3 pi t) N*m at the step's end
    np.testing.assert_allclose(lg["tau_cmd"][:, 0], 10 * np.sin(3 * np.pi * np.arange(100) * 0.02), atol=1e-4)
    res = NewtonBackend([{"strength": 0.9}, {"strength": 1.0}],
                        ShootingConfig(k=K, device=device, control_type="T", holdout_fraction=0.5)).run(lg)
    assert res.control_type == "T"
    fit = [compare_prediction(res.prediction(c)).fit("q") for c in range(2)]
    assert fit[0] > 99.9 and fit[1] < fit[0] - 3.0, fit


def test_base_orientation_channel_is_roll_pitch_yaw():
    # 0.3 rad about y, then 0.2 rad about z (ZYX): q = q_z(0.2) * q_y(0.3), xyzw
    cy, sy, cz, sz = np.cos(0.15), np.sin(0.15), np.cos(0.1), np.sin(0.1)
    q = np.array([-sz * sy, cz * sy, sz * cy, cz * cy])
    np.testing.assert_allclose(quat_to_rpy(q), [0.0, 0.3, 0.2], atol=1e-12)


# ---------------------------------------------------------------------------------------- candidates
def test_candidate_grid_and_defaults(params):
    grid = candidate_grid({"K": 5e5}, strength=[0.8, 0.9], lam=[0.05, 0.1, 0.2])
    assert len(grid) == 6 and grid[0] == {"K": 5e5, "strength": 0.8, "lam": 0.05}
    assert grid[1] == {"K": 5e5, "strength": 0.8, "lam": 0.1}
    with pytest.raises(ValueError, match="unknown parameter"):
        candidate_grid(coulomb=[1.0, 2.0])
    setup = task_setup("biped_jump")
    assert isinstance(setup, RobotSetup) and setup.joint_names == BIPED_JOINT_NAMES
    assert setup.actuator_params.K == params.K and setup.spec.effects == ()
    spec = replay_spec(setup, "P")
    # the replay takes joint targets in rad: action scale 1 around a zero pose, the task's gains
    assert spec.use.control_type == "P" and np.all(spec.action_scale == 1.0) and np.all(spec.q_default == 0.0)
    np.testing.assert_array_equal(spec.kp, setup.spec.kp)
    full = normalise_candidate({"lam": 0.3}, spec)
    # a scalar lambda goes to the tendon joints (knee, ankle of both legs); direct hips keep theirs (0)
    np.testing.assert_array_equal(full["lam"], [0, 0, 0, 0.3, 0.3, 0, 0, 0, 0.3, 0.3])
    np.testing.assert_array_equal(full["strength"], np.ones(10))
    assert full["K"] == 6.5e5 and full["eps"] == 0.05


def test_effect_candidates():
    """``<effect>@<joint>`` candidates: every world simulates the union of the named effects (at their null
    unless the candidate sets them); a parameter the candidate does not name keeps the null."""
    spec = replay_spec(task_setup("biped_jump"), "P")
    cands = [{"strength": 0.9}, {"coulomb_viscous@left_knee_pitch": {"F_c": 2.0, "b": 0.3}},
             {"coulomb_viscous@right_hip_roll": {"b": 0.5}, "coulomb_viscous@left_knee_pitch": {"F_c": 1.0}}]
    full_spec = candidate_spec(spec, cands)
    assert [(i.name, i.joint) for i in full_spec.effects] == [("coulomb_viscous", 3), ("coulomb_viscous", 6)]
    cv = get_effect("coulomb_viscous")
    assert all(np.array_equal(i.theta, cv.null()) for i in full_spec.effects)
    assert candidate_spec(spec, [{"strength": 0.9}]) is spec
    th = [normalise_candidate(c, full_spec)["theta"] for c in cands]
    vec = cv.to_vector  # name -> value, the other parameters (b, v_c) at their null
    np.testing.assert_array_equal(th[0], [cv.null(), cv.null()])
    np.testing.assert_array_equal(th[1], [vec({"F_c": 2.0, "b": 0.3}), cv.null()])
    np.testing.assert_array_equal(th[2], [vec({"F_c": 1.0}), vec({"b": 0.5})])
    np.testing.assert_array_equal(normalise_candidate(cands[0], full_spec)["strength"], np.full(10, 0.9))
    with pytest.raises(ValueError, match="the spec has no such effect"):
        normalise_candidate({"coulomb_viscous@left_hip_pitch": {"F_c": 1.0}}, full_spec)
    with pytest.raises(ValueError, match="unknown parameter"):
        normalise_candidate({"coulomb_viscous@left_knee_pitch": {"Fc": 1.0}}, full_spec)
    with pytest.raises(ValueError, match=r"expected \{parameter: value\}"):
        normalise_candidate({"coulomb_viscous@left_knee_pitch": 2.0}, full_spec)
    with pytest.raises(ValueError, match="unknown effect 'coulomb'"):
        candidate_spec(spec, [{"coulomb@left_knee_pitch": {"F_c": 1.0}}])


def test_candidate_command_line_syntax():
    import argparse

    from legged_tendon.sysid.newton.cli import _candidate

    assert _candidate("strength=0.9,K=6e5") == {"strength": 0.9, "K": 6e5}
    assert _candidate("coulomb_viscous@left_knee_pitch.F_c=2, coulomb_viscous@left_knee_pitch.b=0.3,lam=0.1") == {
        "coulomb_viscous@left_knee_pitch": {"F_c": 2.0, "b": 0.3}, "lam": 0.1}
    for bad, msg in (("coulomb_viscous@left_knee_pitch=2", "an effect parameter is"), ("strength", "name=value"),
                     ("strength=x", "not a number")):
        with pytest.raises(argparse.ArgumentTypeError, match=msg):
            _candidate(bad)


def test_friction_in_the_chain_matches_formula(device, rng):
    """The joint friction the replay's worlds simulate: the coulomb_viscous effect in the simulator's chain
    (Warp), one (F_c, b, v_c) per world and joint, against the nominal chain (NumPy backend) minus the formula."""
    from legged_tendon.actuator.warp_chain import WarpChain

    n, d = 64, 10
    eff = get_effect("coulomb_viscous")
    use = ChainUse(control_type="T", elastic="none", action_scale=(1.0,) * 5)
    nominal = ActuatorSpec.build(task_setup("biped_jump").actuator_params, use, effects=())
    spec = nominal.with_effects([EffectInstance(eff, j, eff.null()) for j in range(d)])
    q, qd = rng.normal(0, 0.3, (n, d)), rng.normal(0, 0.2, (n, d))
    tau = rng.normal(0, 20, (n, d))
    fc, b, vc = rng.uniform(0, 3, (n, d)), rng.uniform(0, 1, (n, d)), rng.uniform(0.02, 0.1, (n, d))
    chain = WarpChain(spec, n, device)
    assert eff.param_names() == ("F_c", "b", "v_c")  # the order of theta's last axis
    chain.set_env_params(theta=np.stack([fc, b, vc], axis=-1))
    arr = lambda x: wp.array(x.astype(np.float32), dtype=float, device=device)
    out = wp.zeros((n, d), dtype=float, device=device)
    chain.step(arr(q), arr(qd), arr(tau), out)
    ref = chain_step(nominal, q, qd, tau, np.zeros((n, d)))
    expected = ref["tau_j"] - fc * np.tanh(qd / vc) - b * qd  # written out: Coulomb (tanh sign, width v_c) + viscous
    np.testing.assert_allclose(out.numpy(), expected, rtol=1e-4, atol=1e-3)
    np.testing.assert_allclose(chain.buffers["tau_j"].numpy(), expected, rtol=1e-4, atol=1e-3)
    # the friction changes the joint torque, not the motor torque
    np.testing.assert_allclose(chain.buffers["tau_m"].numpy(), ref["tau_m"], rtol=1e-4, atol=1e-3)
    assert np.max(np.abs(expected - ref["tau_j"])) > 1.0


# ---------------------------------------------------------------------------------------- bad input
def test_bad_input_raises_one_line_errors(log, backend):
    chans = {k: v for k, v in log.channels.items() if k not in ("base_pos", "base_quat")}
    with pytest.raises(LogError, match="base_pos") as e:
        backend.run(Log(chans, log.meta))
    assert "\n" not in str(e.value)
    motors_only = {k: v for k, v in log.channels.items() if k not in ("q", "qd")}  # no joint state: named with
    with pytest.raises(LogError, match=r"needs 'q', 'qd' .*log has: .*tau_cmd"):  # what the log does have
        backend.run(Log(motors_only, log.meta))
    for bad_k in (0, -3, 2.5):
        with pytest.raises(ValueError, match="k: expected an integer >= 1"):
            ShootingConfig(k=bad_k)
    with pytest.raises(ValueError, match="k: 150 samples per window do not fit a log of 150 samples"):
        NewtonBackend([{}], replace(backend.config, k=150)).run(log)
    with pytest.raises(ValueError, match="unknown parameter 'stiffness'"):
        NewtonBackend([{"stiffness": 1.0}], backend.config).run(log)
    with pytest.raises(ValueError, match="unknown parameter 'coulomb'"):  # the old key: now coulomb_viscous@<joint>
        NewtonBackend([{"coulomb": 2.0}], backend.config).run(log)
    with pytest.raises(ValueError, match="unknown joint 'left_elbow'"):
        NewtonBackend([{"coulomb_viscous@left_elbow": {"F_c": 1.0}}], backend.config).run(log)
    with pytest.raises(ValueError, match="outside its physical bounds"):
        NewtonBackend([{"coulomb_viscous@left_knee_pitch": {"F_c": -1.0}}], backend.config).run(log)
    with pytest.raises(ValueError, match="candidate strength"):
        NewtonBackend([{"strength": -1.0}], backend.config).run(log)
    with pytest.raises(ValueError, match="command_timing"):
        ShootingConfig(command_timing="middle")


# ---------------------------------------------------------------------------------------- command line
def test_workbench_compare_backend_newton(log, tmp_path, capsys, device):
    import json

    from legged_tendon.measurements import write_log
    from legged_tendon.scripts.workbench import main

    path = write_log(log, tmp_path / "crouch.npz")
    rc = main(["compare", "--backend", "newton", "--log", str(path), "--k", str(K), "--device", device,
               "--candidate", "strength=1.0", "--candidate", "strength=0.9", "--json", str(tmp_path / "fit.json")])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "15 windows x 2 candidate(s) = 30 worlds" in out and "candidate: strength=0.9 (lowest training cost)" in out
    q_row = next(line for line in out.splitlines() if line.startswith("q ") and " all " in line)
    assert q_row.split()[3:5] == ["100.0", "100.0"], q_row
    doc = json.loads((tmp_path / "fit.json").read_text())
    assert doc["selected"] == 1 and doc["held_cost"][1] < doc["held_cost"][0]
    # the actuator backend is the plain compare; a bad file is a one-line error with exit status 2
    assert main(["compare", "--backend", "actuator", "--log", str(path)]) == 0
    assert "tau_m" in capsys.readouterr().out
    assert main(["compare", "--backend", "newton", "--log", str(tmp_path / "missing.npz")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("workbench.py compare: error: "), err
