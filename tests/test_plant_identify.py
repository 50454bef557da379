"""The plant (an actuator file with hidden effects) seen through the closed loop's identification.

* ``studies.closed_loop.truth_of``: the plant file's ``[[effects]]`` placed on joints (``joint = "*"``:
  every joint the effect applies to) — compared with the file's numbers written out here.
* ``compare_with_truth`` on a hand-made fit (true values, nulls of effects the plant lacks, Stribeck
  compared on F_c and b, missed effects).
* A scripted (non-learned) rollout of biped_jump on the plant file (``studies.budget.PLANT``): the
  log in the controller's view (``plant_log``) prepared with the training model's parameters
  (``replay_data``) is replayed *exactly* on tau_m and tau_j by the workbench's chain with the
  plant's effects (the same effect definitions run in the simulator and in the replay), and
  ``identify`` finds the plant's command delay (a ``delay`` effect like any other: there is no
  separate action-delay estimate) and friction from the noisy log.
* The tendon motors' encoder channel replays exactly too: the rollout logs the torque each encoder
  reading reflects (``x_tau_m_enc``, the previous physics substep's), and ``identify`` recovers every
  effect of the plant (delay, friction, dead zone, tendon stiffness).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
import warp as wp

from legged_tendon import ROBOTS_DIR
from legged_tendon.actuator.effects import EffectInstance, get_effect
from legged_tendon.assets.actuator_params import load_actuator_params
from legged_tendon.kernels import transmission_ref as tr
from legged_tendon.measurements import BIPED_JOINT_NAMES
from legged_tendon.studies.budget import PLANT
from legged_tendon.studies.closed_loop import INVALID, compare_with_truth, truth_of
from legged_tendon.sysid.refit import FitResult, ParamEstimate

NAMES = list(BIPED_JOINT_NAMES)
D = 10
PLANT_TOML = ROBOTS_DIR / "tendon_biped" / "plant_hidden_effects.toml"
TENDON_JOINTS = ["left_knee_pitch", "left_ankle_pitch", "right_knee_pitch", "right_ankle_pitch"]
DIRECT = [0, 1, 2, 5, 6, 7]  # hip motors: no tendon, their encoders read exactly A^T q
TENDON = [3, 4, 8, 9]
# plant_hidden_effects.toml written out: name -> (params, joints)
PLANT_TRUTH = {"dead_zone": ({"delta": 1.0}, NAMES), "coulomb_viscous": ({"F_c": 2.0, "b": 0.3}, NAMES),
               "tendon_stiffness": ({"s": 0.8}, TENDON_JOINTS), "delay": ({"d": 0.02}, NAMES)}


# ---------------------------------------------------------------------------------------- the truth
def test_truth_of_the_plant_file():
    plant = load_actuator_params(PLANT_TOML)
    truth = truth_of(plant, NAMES)
    want = sorted((name, j, tuple(sorted(p.items()))) for name, (p, joints) in PLANT_TRUTH.items() for j in joints)
    # the file's parameters (an effect's nuisance parameters the file leaves out are at their defaults)
    got = sorted((t["name"], t["joint"], tuple(sorted((k, v) for k, v in t["params"].items()
                                                      if k in PLANT_TRUTH[t["name"]][0]))) for t in truth)
    assert got == want
    assert len(truth) == 10 + 10 + 4 + 10
    for t in truth:
        eff = get_effect(t["name"])
        extra = set(t["params"]) - set(PLANT_TRUTH[t["name"]][0])
        assert all(p.nuisance and t["params"][p.name] == p.null for p in eff.params if p.name in extra), t


def test_truth_of_the_training_model_is_empty(params):
    assert truth_of(params, NAMES) == []
    plant = load_actuator_params(PLANT_TOML)
    assert plant.K == params.K and np.array_equal(plant.lam, params.lam)  # the plant's base is actuators.toml


def _est(label, param, value, ci):
    return ParamEstimate(label, param, "", value, 0.1, ci, (0.0, 30.0), "test")


def test_compare_with_truth_on_a_hand_made_fit():
    truth = truth_of(load_actuator_params(PLANT_TOML), NAMES)
    vec = lambda name, **v: get_effect(name).to_vector(v)
    insts = [EffectInstance(get_effect("dead_zone"), 0, vec("dead_zone", delta=0.95)),
             EffectInstance(get_effect("stribeck"), 3, vec("stribeck", F_c=2.1, dF=0.4, v_s=0.2, b=0.35)),
             EffectInstance(get_effect("motor_lag"), 1, vec("motor_lag", T_m=0.01))]
    ests = [_est("dead_zone@left_hip_pitch", "delta", 0.95, (0.9, 1.05)),
            _est("stribeck@left_knee_pitch", "F_c", 2.1, (2.05, 2.2)),  # truth 2.0 outside
            _est("stribeck@left_knee_pitch", "dF", 0.4, (0.0, 0.6)),  # the plant has none: null 0
            _est("stribeck@left_knee_pitch", "v_s", 0.2, (0.1, 0.3)),  # nuisance: no truth
            _est("stribeck@left_knee_pitch", "b", 0.35, (0.25, 0.4)),
            _est("motor_lag@left_hip_roll", "T_m", 0.01, (0.005, 0.015))]  # not in the plant: null 0
    fit = FitResult(insts, ests, np.eye(6), np.eye(6), 1.0, [], "test", 0.0, 0.0, 100, 1)
    rows, missed = compare_with_truth(fit, truth, NAMES)
    assert [(r["label"], r["param"], r["truth"], r["inside"]) for r in rows] == [
        ("dead_zone@left_hip_pitch", "delta", 1.0, True),
        ("stribeck@left_knee_pitch", "F_c", 2.0, False),
        ("stribeck@left_knee_pitch", "dF", 0.0, True),
        ("stribeck@left_knee_pitch", "v_s", None, None),
        ("stribeck@left_knee_pitch", "b", 0.3, True),
        ("motor_lag@left_hip_roll", "T_m", 0.0, False)]
    assert "dead_zone@left_hip_pitch" not in missed and "coulomb_viscous@left_knee_pitch" not in missed
    assert len(missed) == len(truth) - 2 and "delay@left_hip_pitch" in missed
    rows, missed = compare_with_truth(None, truth, NAMES)
    assert rows == [] and len(missed) == len(truth)


# ---------------------------------------------------------------------------------------- scripted plant rollout
STEPS = 200  # 4 s at 50 Hz per env


@pytest.fixture(scope="module")
def scripted():
    """Two envs of biped_jump on the plant file driven by a fixed sum of sines (no policy)."""
    from legged_tendon.envs.registry import make_env
    from legged_tendon.rl.play import eval_overrides
    from legged_tendon.rl.rollout import record

    wp.config.log_level = wp.LOG_WARNING
    env, _ = make_env("biped_jump", {**eval_overrides(2, nominal=True), **PLANT, "env.episode_length_s": 100.0},
                      device="cpu", seed=0)
    assert env.setup.actuator_file == PLANT_TOML.resolve()
    rng = np.random.default_rng(0)
    f, ph = rng.uniform(0.3, 2.0, (3, D)), rng.uniform(0, 6, (3, D))
    t = np.arange(STEPS) * env.dt
    acts = torch.tensor(0.25 * np.sin(2 * np.pi * f[None] * t[:, None, None] + ph[None]).sum(1) / 1.5,
                        dtype=torch.float32)
    k = iter(range(STEPS))
    ro = record(env, lambda obs: acts[next(k)].repeat(env.num_envs, 1), STEPS)
    info = {"plant": env.setup.actuator_params, "names": list(env.joint_names), "physics_dt": float(env.physics_dt),
            "robot": env.robot.name, "elastic": str(env.cfg.actuator.elastic), "dt": float(env.dt)}
    assert info["physics_dt"] == 0.005 and info["dt"] == 0.02 and info["names"] == NAMES
    return ro, info


def _log(scripted, sensors):
    from legged_tendon.studies.closed_loop import plant_log

    ro, i = scripted
    return plant_log(ro, i["plant"], i["names"], i["physics_dt"], [0, 1], robot=i["robot"], elastic=i["elastic"],
                     sensors=sensors, seed=3)


def _truth_instances(i, names=None):
    truth = truth_of(i["plant"], i["names"])
    return [EffectInstance(get_effect(t["name"]), i["names"].index(t["joint"]),
                           get_effect(t["name"]).to_vector(t["params"]))
            for t in truth if names is None or t["name"] in names]


@pytest.fixture(scope="module")
def exact(scripted, params):
    """The noise-free log prepared with the training model's parameters (as the closed loop does)."""
    from legged_tendon.studies.closed_loop import replay_data

    log = _log(scripted, None)
    return log, replay_data(log, params)


def test_rollout_log_is_in_the_controllers_view(scripted, exact, params):
    ro, _ = scripted
    log, data = exact
    A = params.torque_map()
    ok = log[INVALID][:, 0] < 0.5
    assert log.num_samples == 2 * STEPS and 0 < (~ok).sum() < 0.1 * log.num_samples
    err = (log["m_pos"] - tr.joint_to_motor_pos(log["q"], A, 2))[ok][:, DIRECT]
    assert np.abs(err).max() < 1e-5
    raw_q = np.concatenate([ro.channels["q"][:, e] for e in (0, 1)]).astype(np.float64)
    raw = (log["m_pos"] - tr.joint_to_motor_pos(raw_q, A, 2))[ok][:, DIRECT]
    assert np.abs(raw).max() > 1e-3  # the state after the step is not what the chain saw
    assert not data.valid[~ok].any()  # flagged samples are left out of the comparison


def _worst(data, model, channels):
    out = model.outputs()
    return max(np.abs(out[c] - data.measured[c])[data.valid].max() for c in channels)


def test_rollout_log_is_replayed_exactly_by_the_plant_effects(scripted, exact):
    from legged_tendon.sysid.model import Model

    _, i = scripted
    _, data = exact
    torques = ("tau_m", "tau_j")
    worst = _worst(data, Model(data, _truth_instances(i)), torques)
    assert worst < 5e-3, f"plant effects replay the rollout to {worst:.3g} N*m"
    assert _worst(data, Model(data, ()), torques) > 0.5  # without them the replay is far off
    # every motor-command effect is needed, the delay included
    assert _worst(data, Model(data, _truth_instances(i, ("dead_zone", "coulomb_viscous"))), torques) > 0.5
    assert _worst(data, Model(data, _truth_instances(i, ("delay", "coulomb_viscous"))), torques) > 0.5


def test_encoder_error_is_replayed_by_the_plant_effects(scripted, exact):
    """The simulator logs the torque each encoder reading reflects (x_tau_m_enc: the previous physics
    substep's, not the previous log sample's); with it the plant's tendon effect replays exactly."""
    from legged_tendon.sysid.model import Model

    _, i = scripted
    _, data = exact
    enc = data.measured["enc_err"][data.valid][:, TENDON]
    assert np.abs(enc).max() > 0.01  # the softer tendons stretch visibly
    out = Model(data, _truth_instances(i)).outputs()["enc_err"][data.valid][:, TENDON]
    assert np.abs(out - enc).max() < 1e-3


@pytest.fixture(scope="module")
def identified(scripted, params):
    from legged_tendon.studies.closed_loop import identify, replay_data
    from legged_tendon.sysid.sensors import SensorConfig
    from legged_tendon.sysid.workflow import LoopResult

    _, i = scripted
    ident = identify(replay_data(_log(scripted, SensorConfig(delay_s=0.0)), params), max_rounds=5)
    assert isinstance(ident, LoopResult)
    rows, missed = compare_with_truth(ident.fit, truth_of(i["plant"], i["names"]), i["names"])
    return ident, rows, missed


# tolerances: tendon stiffness s within 0.02, dead zone within 0.1 N*m, Coulomb friction within 0.3 N*m, viscous
# friction within 0.25 N*m*s/rad, command delay within 2 ms (a tenth of a log sample)
TOL = {"s": 0.02, "delta": 0.1, "F_c": 0.3, "b": 0.25, "d": 0.002}


def _check_rows(rows, names):
    """Tolerances and interval coverage of the physical parameters (nuisance parameters have no truth to meet)."""
    judged = []
    for r in rows:
        name = r["label"].split("@")[0]
        if name not in names or next(p for p in get_effect(name).params if p.name == r["param"]).nuisance:
            continue
        if r["truth"] is not None:
            assert abs(r["value"] - r["truth"]) <= TOL.get(r["param"], 0.3), r
        if r["inside"] is not None:
            judged.append(r["inside"])
    return judged


def test_identification_finds_the_command_delay_and_the_friction(identified):
    """The plant's 20 ms command latency (a delay effect on every motor) and its joint friction are found on every
    joint, within the tolerances, with at least 90 % of the 95 % intervals holding the true value, and the
    identification adds no effect the plant does not have."""
    ident, rows, missed = identified
    assert ident.fit is not None and ident.stop_reason
    for eff in ("delay", "coulomb_viscous"):
        assert [m for m in missed if m.startswith(eff + "@")] == [], eff
    assert {inst.name for inst in ident.instances} <= set(PLANT_TRUTH) | {"stribeck"}
    judged = _check_rows(rows, ("delay", "coulomb_viscous", "stribeck"))
    assert len(judged) >= 30 and sum(judged) >= 0.9 * len(judged)
    delays = {r["label"]: r["value"] for r in rows if r["param"] == "d"}
    assert len(delays) == D


def test_identification_recovers_every_plant_effect(identified):
    """All 34 plant effects (delay, friction and dead zone on 10 joints, 4 tendon stiffnesses) from 2 envs x 4 s:
    needs the logged encoder torque (x_tau_m_enc) and the noise scales re-estimated once the 20 ms delay's
    rough misfit is gone (sysid.workflow.rescaled_noise)."""
    _, rows, missed = identified
    assert missed == []
    judged = _check_rows(rows, set(PLANT_TRUTH) | {"stribeck"})
    assert len(judged) >= 44 and sum(judged) >= 0.9 * len(judged)
