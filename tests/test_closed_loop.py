"""The closed loop (studies.closed_loop): identify the plant from a policy's rollout, export the fitted
effects to an actuator file, retrain on that file, gap before and after.

* end to end on a tiny CPU budget (1 PPO iteration, 2 envs): every file and run is produced, the
  retraining is a warm start on the exported actuators_identified.toml (``actuator.file``), every
  policy is evaluated on its training model and on the plant, and the report gets the "Closing the
  loop" tables (numbers only checked for sanity);
* run_experiments calls the loop for biped_jump only when ``Budget.close_loop`` is set (stand-ins
  for training, evaluation and the loop: no simulation);
* the log builder's input checks on synthetic data, the loop's budget checks, the export filter.

The identification itself is tested against the truth in tests/test_plant_identify.py.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from legged_tendon.measurements import read_log
from legged_tendon.studies import experiments, units
from legged_tendon.studies.budget import PLANT, REPORT_METRICS, Budget
from legged_tendon.studies.closed_loop import INVALID, LoopConfig, close_loop, plant_log
from legged_tendon.studies.results_report import write_report

D = 10


@pytest.fixture(scope="module")
def loop(tmp_path_factory):
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    from legged_tendon.rl.runs import find_checkpoint

    out = tmp_path_factory.mktemp("close_loop")
    b = Budget(iterations=1, num_envs=2, seeds=(1,), eval_envs=2, eval_seconds=1.0, device="cpu")
    run_dir = units._train("biped_jump", 1, b, out / "logs")
    ckpt = find_checkpoint(run_dir)
    cfg = LoopConfig(iterations=1, num_envs=2, eval_envs=2, eval_seconds=1.0, id_envs=2, id_seconds=2.0,
                     max_rounds=2, device="cpu")
    res = close_loop("biped_jump", run_dir, ckpt, PLANT, cfg, out / "cl", seed=1, progress=lambda s: None)
    return out, ckpt, res


def test_loop_writes_log_model_and_results(loop):
    out, _, res = loop
    log = read_log(out / "cl" / "plant_rollout.npz")
    assert log.num_samples == 2 * 100  # 2 envs x 2 s at 50 Hz, concatenated
    for ch in ("q", "qd", "m_pos", "tau_cmd", "tau_m", "tau_j", "tau_m_bound", "actions", "q_target", INVALID):
        assert ch in log
    assert log[INVALID][0, 0] == 1.0 and log[INVALID][100, 0] == 1.0  # each env's first sample
    idn = res["identification"]
    assert 0 < idn["used_samples"] < idn["samples"] == log.num_samples
    assert "action_delay" not in idn and "mapped_overrides" not in idn  # the delay is an effect like any other
    assert idn["exported"] == str(out / "cl" / "actuators_identified.toml")
    from legged_tendon import ROBOTS_DIR
    from legged_tendon.assets.actuator_params import load_actuator_params

    fitted = load_actuator_params(idn["exported"])
    model = load_actuator_params(ROBOTS_DIR / "tendon_biped" / "actuators.toml")
    assert fitted.K == model.K and np.array_equal(fitted.lam, model.lam)  # a copy of the training model's file
    labels = {f"{e['name']}@{e['joint']}" for e in fitted.effects}
    assert len(labels) == len(fitted.effects)  # one [[effects]] table per exported instance
    assert labels <= {r["label"] for r in idn["rows"]}  # only fitted instances are exported
    assert json.loads((out / "cl" / "close_loop.json").read_text())["identification"]["samples"] == idn["samples"]


def test_truth_is_the_plant_files_effects(loop):
    _, _, res = loop
    idn = res["identification"]
    assert res["plant"] == PLANT
    truth = {r["label"]: r["truth"] for r in idn["rows"] if r["param"] in ("delta", "d", "s", "F_c", "b")}
    # plant_hidden_effects.toml: dead zone 1 N*m, F_c 2 N*m, b 0.3 N*m*s/rad, tendons s = 0.8, 20 ms delay;
    # an effect the plant lacks has its null as truth
    want = {"dead_zone": {1.0}, "delay": {0.02}, "tendon_stiffness": {0.8}, "coulomb_viscous": {2.0, 0.3}}
    for label, t in truth.items():
        name = label.split("@")[0]
        if name in want:
            assert t in want[name], (label, t)
    assert all(m.split("@")[0] in want for m in idn["missed"])


def test_retraining_uses_the_exported_actuator_file(loop):
    _, _, res = loop
    exported = res["identification"]["exported"]
    retrained, control = res["runs"]["retrained"], res["runs"]["control"]
    assert retrained["train_overrides"] == {"actuator.file": exported}
    env_cfg = lambda r: json.loads((Path(r["run_dir"]) / "env_cfg.json").read_text())
    assert env_cfg(retrained)["actuator"]["file"] == exported
    assert env_cfg(control)["actuator"]["file"] is None  # the control arm keeps the training model


def test_every_policy_evaluated_on_model_and_plant(loop):
    _, _, res = loop
    assert set(res["runs"]) == {"original", "retrained", "control"}
    for arm, r in res["runs"].items():
        for where in ("model", "plant"):
            assert set(REPORT_METRICS) <= set(r[where]), (arm, where)
            assert all(math.isfinite(float(r[where][k])) for k in REPORT_METRICS)
    assert res["runs"]["control"]["train_overrides"] == {}


def test_retraining_is_a_warm_start(loop):
    _, ckpt, res = loop
    count = lambda p: int(torch.load(p, weights_only=False)["actor_state_dict"]["obs_normalizer.count"])
    before = count(ckpt)
    assert before > 0
    for arm in ("retrained", "control"):
        assert count(res["runs"][arm]["checkpoint"]) > before  # normaliser statistics carried over and extended


def test_report_has_the_closing_the_loop_tables(loop, tmp_path):
    _, _, res = loop
    orig = res["runs"]["original"]
    results = {"budget": {"iterations": 1, "num_envs": 2, "seeds": [1], "eval_envs": 2, "eval_seconds": 1.0,
                          "plant": dict(PLANT)},
               "runs": {"biped_jump/1": {"task": "biped_jump", "seed": 1, "model": orig["model"],
                                         "plant": orig["plant"]}},
               "wall_clock_s": 1.0, "close_loop": {"biped_jump/1": res}}
    text = write_report(results, tmp_path / "r.md", "cmd", "hw").read_text()
    assert "## Closing the loop" in text
    assert "### Identified effects vs the plant" in text and "### Model-to-plant gap before and after" in text
    for r in res["identification"]["rows"]:
        assert f"| {r['label']} | {r['param']} |" in text
    gap = text.split("### Model-to-plant gap")[1]
    rows = [ln for ln in gap.splitlines() if ln.startswith("| ") and not ln.startswith("| metric") and "---" not in ln]
    assert len(rows) == len(REPORT_METRICS)
    assert all(len(ln.split("|")) == (2 + 6) + 2 for ln in rows)  # metric, unit, 3 gaps, 3 plant values
    o = orig["model"]["peak_joint_power"], orig["plant"]["peak_joint_power"]
    assert f"{o[1] - o[0]:.4g} +- 0" in gap  # the original's gap = plant - model


def test_run_experiments_closes_the_loop_only_when_asked(monkeypatch, tmp_path):
    calls = []
    metrics = {k: 1.0 for k in REPORT_METRICS}
    monkeypatch.setattr(units, "_train", lambda task, seed, b, root: tmp_path / f"{task}_{seed}")
    monkeypatch.setattr(units, "find_checkpoint", lambda rd: rd / "model_0.pt")
    monkeypatch.setattr(units, "evaluate", lambda *a, **k: (dict(metrics), None, None, None))
    monkeypatch.setattr(experiments, "compare_figure", lambda *a, **k: a[4])

    def fake_loop(task, run_dir, ckpt, plant, cfg, out, *, seed, original, progress):
        calls.append((task, seed, plant, cfg, original))
        return {"task": task}

    monkeypatch.setattr(units.loop, "close_loop", fake_loop)
    b = Budget(iterations=3, num_envs=2, seeds=(1, 2), eval_envs=2, eval_seconds=1.0, device="cpu")
    res = experiments.run_experiments(b, tmp_path / "a", progress=lambda m: None)
    assert calls == [] and "close_loop" not in res
    b.close_loop, b.close_loop_envs = True, 3
    res = experiments.run_experiments(b, tmp_path / "b", progress=lambda m: None)
    assert [(t, s) for t, s, _, _, _ in calls] == [("biped_jump", 1), ("biped_jump", 2)]
    assert set(res["close_loop"]) == {"biped_jump/1", "biped_jump/2"}
    plant, cfg, original = calls[0][2:]
    assert plant == PLANT
    assert cfg.iterations == 3 and cfg.id_envs == 3 and cfg.eval_envs == 2 and original == {"model": metrics,
                                                                                           "plant": metrics}


def test_units_evaluate_on_model_and_plant_with_the_env_overrides(monkeypatch, tmp_path):
    seen = []
    monkeypatch.setattr(units, "_train", lambda task, seed, b, root: tmp_path / f"{task}_{seed}")
    monkeypatch.setattr(units, "find_checkpoint", lambda rd: rd / "model_4.pt")

    def fake_eval(task, run_dir, ckpt, overrides, device, seconds, seed):
        seen.append(dict(overrides))
        return {"apex_gain": float(len(seen))}, f"ro{len(seen)}", None, None

    monkeypatch.setattr(units, "evaluate", fake_eval)
    b = Budget(iterations=5, num_envs=2, seeds=(1,), eval_envs=3, eval_seconds=1.0, device="cpu",
               env_overrides={"sim.physics_dt": 0.004})
    u = units.run_unit("biped_jump_direct", 1, b, tmp_path, progress=lambda m: None)
    model, plant = seen
    assert model["sim.physics_dt"] == 0.004 and plant["sim.physics_dt"] == 0.004
    assert "actuator.file" not in model and model["env.num_envs"] == 3
    assert all(plant[k] == v for k, v in PLANT.items())  # the direct policy meets the coupled plant
    assert u.entry["model"] == {"apex_gain": 1.0} and u.entry["plant"] == {"apex_gain": 2.0}
    assert u.entry["iterations"] == 5 and u.close_loop is None and u.rollouts == ("ro1", "ro2")


# ---------------------------------------------------------------------------------------- synthetic
def _fake_rollout(T: int = 60, N: int = 2):
    rng = np.random.default_rng(2)
    ch = {k: rng.standard_normal((T, N, D)).astype(np.float32) for k in
          ("q", "qd", "m_pos", "m_vel", "tau_m", "tau_j", "tau_cmd", "tau_m_bound", "actions", "q_target")}
    done = np.zeros((T, N), bool)
    done[30, 1] = True
    return SimpleNamespace(channels=ch, done=done, dt=0.02)


def test_plant_log_flags_starts_and_resets(params):
    log = plant_log(_fake_rollout(), params, [f"j{i}" for i in range(D)], 0.005, [0, 1], robot="tendon_biped",
                    elastic="residual")
    flags = np.flatnonzero(log[INVALID][:, 0])
    assert flags.tolist() == [0, 60, 90, 91]
    assert log.meta["conventions"]["tendon_stretch"] == "residual"


@pytest.mark.parametrize("kw, message", [({"env_ids": [2]}, "env_ids"), ({"env_ids": []}, "env_ids"),
                                         ({"physics_dt": 0.05}, "physics_dt"), ({"physics_dt": 0.0}, "physics_dt"),
                                         ({"sensors": "delay"}, "delay_s")])
def test_plant_log_rejects_bad_input(params, kw, message):
    from legged_tendon.sysid.sensors import SensorConfig

    args = {"env_ids": [0], "physics_dt": 0.005, "sensors": None, **kw}
    if args["sensors"] == "delay":
        args["sensors"] = SensorConfig(delay_s=0.02)
    with pytest.raises(ValueError, match=message):
        plant_log(_fake_rollout(), params, [f"j{i}" for i in range(D)], args["physics_dt"], args["env_ids"],
                  robot="tendon_biped", elastic="residual", sensors=args["sensors"])


def test_plant_log_gives_the_chains_state(params):
    """q is the state the chain saw (q_after - physics_dt qd_after), qd = A^-T m_vel; tau and m_pos pass as they are."""
    from legged_tendon.kernels.transmission_ref import motor_to_joint_pos

    ro = _fake_rollout()
    log = plant_log(ro, params, [f"j{i}" for i in range(D)], 0.005, [1], robot="tendon_biped", elastic="residual")
    c = {k: v[:, 1].astype(np.float64) for k, v in ro.channels.items()}
    np.testing.assert_allclose(log["q"], c["q"] - 0.005 * c["qd"], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(log["qd"], motor_to_joint_pos(c["m_vel"], params.torque_map(), 2), rtol=1e-12,
                               atol=1e-12)
    for k in ("m_pos", "tau_m", "tau_j", "tau_cmd", "tau_m_bound", "actions", "q_target"):
        np.testing.assert_array_equal(log[k], c[k])
    np.testing.assert_allclose(np.diff(log["time"]), 0.02)


def test_loop_config_rejects_bad_budget():
    with pytest.raises(ValueError, match="id_envs"):
        LoopConfig(id_envs=0)
    with pytest.raises(ValueError, match="id_seconds"):
        LoopConfig(id_seconds=0.0)


def test_budget_loop_config_defaults_to_the_training_budget():
    cfg = units.loop_config(Budget(iterations=7, num_envs=5, eval_envs=3, eval_seconds=2.0, device="cpu"))
    assert (cfg.iterations, cfg.num_envs, cfg.eval_envs, cfg.id_seconds, cfg.device) == (7, 5, 3, 2.0, "cpu")
    assert units.loop_config(Budget(iterations=7, close_loop_iterations=2)).iterations == 2
    assert units.loop_config(Budget(close_loop_envs=6)).id_envs == 6


def test_parameters_at_a_bound_are_not_simulated():
    from legged_tendon.actuator.effects import EffectInstance, get_effect
    from legged_tendon.measurements import BIPED_JOINT_NAMES
    from legged_tendon.sysid.refit import FitResult, ParamEstimate
    from legged_tendon.sysid.workflow import trusted_instances

    names = list(BIPED_JOINT_NAMES)
    cv, dz = get_effect("coulomb_viscous"), get_effect("dead_zone")
    # b = 10 sits at a bound (not its null 0): not identified, simulated at its null; a dead zone of 20 N*m at a
    # bound too: nothing left of that instance
    insts = [EffectInstance(cv, 1, cv.to_vector({"F_c": 1.4, "b": 10.0})), EffectInstance(dz, 2, [20.0]),
             EffectInstance(dz, 3, [1.0])]
    est = lambda inst, p, v, at: ParamEstimate(inst.label(names), p, "", v, 0.1, (v - 0.1, v), (0.0, 30.0), "x", at)
    fitted = {"F_c": (1.4, False), "b": (10.0, True)}  # (value, at a bound); any other parameter at its null
    ests = [est(insts[0], p.name, *fitted.get(p.name, (p.null, False))) for p in cv.params]
    ests += [est(insts[1], "delta", 20.0, True), est(insts[2], "delta", 1.0, False)]
    n = len(ests)
    fit = FitResult(insts, ests, np.eye(n), np.eye(n), 1.0, [], "test", 0.0, 0.0, 10, 1)
    kept, notes = trusted_instances(fit, names)
    assert [(i.name, i.joint, i.effect.to_dict(i.theta)["F_c"], i.effect.to_dict(i.theta)["b"]) for i in kept[:1]] \
        == [("coulomb_viscous", 1, 1.4, 0.0)]
    assert [(i.name, i.joint, list(i.theta)) for i in kept[1:]] == [("dead_zone", 3, [1.0])]
    assert len(notes) == 3 and "left_hip_roll.b = 10" in notes[0] and "left out" in notes[2]
    assert trusted_instances(None, names) == ([], [])
