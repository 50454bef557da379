"""The closed loop (rl.closed_loop): identify the plant from a policy's rollout, retrain on it, gap
before and after.

* end to end on a tiny CPU budget (1 PPO iteration, 2 envs): every file and run is produced, the
  retraining is a warm start, every policy is evaluated on its training model and on the plant, and
  the report gets the "Closing the loop" tables (numbers only checked for sanity);
* run_experiments calls the loop for biped_jump only when ``Budget.close_loop`` is set (stand-ins
  for training, evaluation and the loop: no simulation);
* the action-delay estimate and the log builder's input checks on synthetic data.

The identification itself is tested against the truth in tests/test_sysid_to_env.py.
"""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from legged_tendon.measurements import Log, make_meta, read_log
from legged_tendon.rl import experiments
from legged_tendon.studies.closed_loop import INVALID, LoopConfig, action_delay, close_loop, plant_log
from legged_tendon.studies.experiments import PLANT, REPORT_METRICS, Budget
from legged_tendon.studies.results_report import write_report

D = 10


@pytest.fixture(scope="module")
def loop(tmp_path_factory):
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    from legged_tendon.rl.runs import find_checkpoint

    out = tmp_path_factory.mktemp("close_loop")
    b = Budget(iterations=1, num_envs=2, seeds=(1,), eval_envs=2, eval_seconds=1.0, device="cpu")
    run_dir = experiments._train("biped_jump", 1, b, out / "logs")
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
    assert idn["action_delay"]["truth_steps"] == PLANT["plant.extra_delay_steps"]
    assert idn["mapped_overrides"]["plant.enabled"] is True
    assert len(idn["mapped_overrides"]["plant.deadband"]) == D
    from legged_tendon.assets.actuator_params import load_actuator_params

    fitted = load_actuator_params(idn["exported"])
    assert len(fitted.effects) == len({r["label"] for r in idn["rows"]})  # one [[effects]] table per instance
    assert json.loads((out / "cl" / "close_loop.json").read_text())["identification"]["samples"] == idn["samples"]


def test_every_policy_evaluated_on_model_and_plant(loop):
    _, _, res = loop
    assert set(res["runs"]) == {"original", "retrained", "control"}
    for arm, r in res["runs"].items():
        for where in ("model", "plant"):
            assert set(REPORT_METRICS) <= set(r[where]), (arm, where)
            assert all(math.isfinite(float(r[where][k])) for k in REPORT_METRICS)
    assert res["runs"]["retrained"]["train_overrides"] == res["identification"]["mapped_overrides"]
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
    assert "action delay (command echo)" in text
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
    monkeypatch.setattr(experiments, "_train", lambda task, seed, b, root: tmp_path / f"{task}_{seed}")
    monkeypatch.setattr(experiments, "find_checkpoint", lambda rd: rd / "model_0.pt")
    monkeypatch.setattr(experiments, "evaluate", lambda *a, **k: (dict(metrics), None, None, None))
    monkeypatch.setattr(experiments, "compare_figure", lambda *a, **k: a[4])

    def fake_loop(task, run_dir, ckpt, plant, cfg, out, *, seed, original, progress):
        calls.append((task, seed, cfg, original))
        return {"task": task}

    monkeypatch.setattr(experiments, "close_loop", fake_loop)
    b = Budget(iterations=3, num_envs=2, seeds=(1, 2), eval_envs=2, eval_seconds=1.0, device="cpu")
    res = experiments.run_experiments(b, tmp_path / "a", progress=lambda m: None)
    assert calls == [] and "close_loop" not in res
    b.close_loop, b.close_loop_envs = True, 3
    res = experiments.run_experiments(b, tmp_path / "b", progress=lambda m: None)
    assert [(t, s) for t, s, _, _ in calls] == [("biped_jump", 1), ("biped_jump", 2)]
    assert set(res["close_loop"]) == {"biped_jump/1", "biped_jump/2"}
    cfg, original = calls[0][2], calls[0][3]
    assert cfg.iterations == 3 and cfg.id_envs == 3 and cfg.eval_envs == 2 and original == {"model": metrics,
                                                                                           "plant": metrics}


# ---------------------------------------------------------------------------------------- synthetic
def _echo_log(delay: int, T: int = 300, flagged: tuple[int, ...] = ()) -> Log:
    rng = np.random.default_rng(1)
    a = rng.uniform(-1, 1, (T, D))
    applied = np.vstack([np.zeros((delay, D)), a[:T - delay]]) if delay else a
    ch = {"time": np.arange(T) * 0.02, "actions": a, "q_target": 0.1 + 0.4 * applied}
    bad = np.zeros(T)
    bad[list(flagged)] = 1.0
    ch[INVALID] = bad
    return Log(ch, make_meta("tendon_biped", 50.0))


@pytest.mark.parametrize("delay", [0, 1, 3])
def test_action_delay_finds_the_echo_lag(delay):
    est = action_delay(_echo_log(delay, flagged=(0, 120, 121)))
    assert est.steps == delay
    assert est.seconds == pytest.approx(0.02 * delay)
    assert est.rms[delay] < 1e-9 < min(r for k, r in enumerate(est.rms) if k != delay)


def test_action_delay_needs_both_channels():
    log = Log({"time": np.arange(10) * 0.02, "actions": np.zeros((10, D))}, make_meta("tendon_biped", 50.0))
    with pytest.raises(ValueError, match="q_target"):
        action_delay(log)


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


@pytest.mark.parametrize("kw, message", [({"env_ids": [2]}, "env_ids"), ({"substep_dt": 0.05}, "substep_dt"),
                                         ({"sensors": "delay"}, "delay_s")])
def test_plant_log_rejects_bad_input(params, kw, message):
    from legged_tendon.sysid.sensors import SensorConfig

    args = {"env_ids": [0], "substep_dt": 0.005, "sensors": None, **kw}
    if args["sensors"] == "delay":
        args["sensors"] = SensorConfig(delay_s=0.02)
    with pytest.raises(ValueError, match=message):
        plant_log(_fake_rollout(), params, [f"j{i}" for i in range(D)], args["substep_dt"], args["env_ids"],
                  robot="tendon_biped", elastic="residual", sensors=args["sensors"])


def test_loop_config_rejects_bad_budget():
    with pytest.raises(ValueError, match="id_envs"):
        LoopConfig(id_envs=0)
    with pytest.raises(ValueError, match="id_seconds"):
        LoopConfig(id_seconds=0.0)


def test_budget_loop_config_defaults_to_the_training_budget():
    cfg = Budget(iterations=7, num_envs=5, eval_envs=3, eval_seconds=2.0, device="cpu").loop_config()
    assert (cfg.iterations, cfg.num_envs, cfg.eval_envs, cfg.id_seconds, cfg.device) == (7, 5, 3, 2.0, "cpu")
    assert Budget(iterations=7, close_loop_iterations=2).loop_config().iterations == 2


def test_parameters_at_a_bound_are_not_simulated():
    from legged_tendon.measurements import BIPED_JOINT_NAMES
    from legged_tendon.studies.closed_loop import trusted_instances
    from legged_tendon.actuator.effects import EffectInstance, get_effect
    from legged_tendon.sysid.refit import FitResult, ParamEstimate

    names = list(BIPED_JOINT_NAMES)
    cv, dz = get_effect("coulomb_viscous"), get_effect("dead_zone")
    insts = [EffectInstance(cv, 1, [1.4, 10.0]), EffectInstance(dz, 2, [20.0]), EffectInstance(dz, 3, [1.0])]
    est = lambda inst, p, v, at: ParamEstimate(inst.label(names), p, "", v, 0.1, (v - 0.1, v), (0.0, 30.0), "x", at)
    ests = [est(insts[0], "F_c", 1.4, False), est(insts[0], "b", 10.0, True), est(insts[1], "delta", 20.0, True),
            est(insts[2], "delta", 1.0, False)]
    fit = FitResult(insts, ests, np.eye(4), np.eye(4), 1.0, [], "test", 0.0, 0.0, 10, 1)
    kept, notes = trusted_instances(fit, names)
    assert [(i.name, i.joint, list(i.theta)) for i in kept] == [("coulomb_viscous", 1, [1.4, 0.0]),
                                                                ("dead_zone", 3, [1.0])]
    assert len(notes) == 3 and "left_hip_roll.b = 10" in notes[0] and "left out" in notes[2]
    assert trusted_instances(None, names) == ([], [])
