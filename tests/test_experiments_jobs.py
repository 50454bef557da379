"""The experiments runner's parallel path: merging the units' parts, the worker arguments, the CLI checks,
and one run with two concurrent worker processes on a tiny CPU budget with a wall-clock budget per training."""

from __future__ import annotations

import argparse
import random

import pytest

from legged_tendon.scripts.experiments import main
from legged_tendon.studies.budget import PLANT, TASKS, Budget, UnitResult, iterations_run, merge_units
from legged_tendon.studies.experiments import main_args, worker_from_args
from legged_tendon.studies.jobs import UnitFailed, part_path, read_part, run_parallel, worker_argv, write_part
from legged_tendon.studies.results_report import training_table

SEEDS = (3, 7)


def _unit(task: str, seed: int) -> UnitResult:
    """A fake unit result whose numbers name its unit (so a mix-up between units shows)."""
    entry = {"task": task, "seed": seed, "run_dir": f"/runs/{task}_{seed}", "model": {"apex_gain": seed + 0.5},
             "plant": {"apex_gain": seed + 0.25}, "iterations": seed * 10, "train_s": seed * 1.5}
    loop = {"gap": f"{task}-{seed}"} if task == "biped_jump" else None
    ro = (f"ro_model_{task}", f"ro_plant_{task}") if seed == SEEDS[0] else None
    return UnitResult(task, seed, entry, loop, ro)


def _expected(b: Budget) -> tuple[dict, dict]:
    """What the sequential loop has always built for these entries, written out by hand."""
    runs = {}
    for task in TASKS:
        for seed in SEEDS:
            runs[f"{task}/{seed}"] = {"task": task, "seed": seed, "run_dir": f"/runs/{task}_{seed}",
                                      "model": {"apex_gain": seed + 0.5}, "plant": {"apex_gain": seed + 0.25},
                                      "iterations": seed * 10, "train_s": seed * 1.5}
    budget = {"iterations": 5, "num_envs": 8, "seeds": [3, 7], "eval_envs": 2, "eval_seconds": 1.0, "device": "cpu",
              "plant": {"actuator.file": "my_plant.toml"}, "close_loop": True, "close_loop_iterations": 0,
              "close_loop_envs": 4, "max_time_s": 12.5, "env_overrides": {"sim.physics_dt": 0.004}}
    results = {"budget": budget, "runs": runs,
               "close_loop": {"biped_jump/3": {"gap": "biped_jump-3"}, "biped_jump/7": {"gap": "biped_jump-7"}}}
    rollouts = {t: (f"ro_model_{t}", f"ro_plant_{t}") for t in TASKS}
    return results, rollouts


def _budget() -> Budget:
    return Budget(iterations=5, num_envs=8, seeds=SEEDS, eval_envs=2, eval_seconds=1.0, device="cpu",
                  plant={"actuator.file": "my_plant.toml"}, close_loop=True, max_time_s=12.5,
                  env_overrides={"sim.physics_dt": 0.004})


def test_merge_gives_the_sequential_results_in_any_order():
    b = _budget()
    parts = [_unit(t, s) for t in TASKS for s in SEEDS]
    random.Random(0).shuffle(parts)
    results, rollouts = merge_units(b, parts)
    want_results, want_rollouts = _expected(b)
    assert results == want_results and rollouts == want_rollouts
    assert list(results["runs"]) == list(want_results["runs"])  # the sequential order, whatever the finish order


def test_parts_round_trip_through_files(tmp_path):
    b = _budget()
    for t in TASKS:
        for s in SEEDS:
            write_part(part_path(tmp_path, t, s), _unit(t, s))
    assert not list((tmp_path / "parts").glob("*.tmp"))
    back = [read_part(part_path(tmp_path, t, s)) for t in reversed(TASKS) for s in SEEDS]
    assert merge_units(b, back) == _expected(b)


def test_merge_rejects_missing_duplicate_and_foreign_units():
    b = _budget()
    parts = [_unit(t, s) for t in TASKS for s in SEEDS]
    with pytest.raises(ValueError, match="biped_jump_direct/7"):
        merge_units(b, parts[:-1])
    with pytest.raises(ValueError, match="given twice"):
        merge_units(b, parts + parts[:1])
    with pytest.raises(ValueError, match="biped_jump/99"):
        merge_units(b, parts + [_unit("biped_jump", 99)])


def test_worker_arguments_round_trip(tmp_path):
    b = Budget(iterations=17, num_envs=33, seeds=(4, 9), eval_envs=3, eval_seconds=2.5, device="cuda:0",
               plant={**PLANT, "actuator.file": "/some/where/plant.toml"}, close_loop=True, close_loop_iterations=6,
               close_loop_envs=2, max_time_s=90.0, env_overrides={"sim.physics_dt": 0.004, "observations.clip": 50.0})
    ap = argparse.ArgumentParser()
    main_args(ap)
    got = worker_from_args(ap.parse_args(worker_argv(b, tmp_path, "biped_jump_static", 9)))
    assert got == (b, tmp_path, "biped_jump_static", 9)
    assert got[0].seeds == (4, 9)
    assert got[0].env_overrides == {"sim.physics_dt": 0.004, "observations.clip": 50.0}
    assert got[0].plant["actuator.file"] == "/some/where/plant.toml"


def test_default_budget_uses_the_plant_file():
    b = Budget()
    assert b.plant["actuator.file"] == "plant_hidden_effects.toml" and b.env_overrides == {}
    b.plant["actuator.file"] = "changed.toml"  # each budget owns its dicts
    assert Budget().plant["actuator.file"] == "plant_hidden_effects.toml" and PLANT["actuator.file"] == (
        "plant_hidden_effects.toml")


@pytest.mark.parametrize("argv, message", [
    (["--jobs", "0"], "--jobs must be >= 1, got 0"),
    (["--max_time_s", "0"], "--max_time_s must be > 0 seconds, got 0.0"),
    (["--max_time_s", "-3"], "--max_time_s must be > 0 seconds, got -3.0"),
    (["--seeds", "1", "1"], "--seeds must be distinct"),
    (["--only", "biped_walk", "1", "--budget_json", "{}"], "--only: unknown task 'biped_walk'"),
    (["--only", "biped_jump", "5", "--budget_json", Budget(seeds=(1,)).to_json()], "seed 5 is not among"),
    (["--only", "biped_jump", "1"], "--only needs --budget_json"),
    (["--only", "biped_jump", "1", "--budget_json", '{"iterations": 3, "colour": 1}'], "unexpected keyword"),
    (["--set", "sim.dt=0.004"], "'sim.dt'"),  # renamed sim.physics_dt
    (["--set", "sim.physics_dt"], "expected <section>.<key>=VALUE"),
])
def test_bad_arguments_fail_with_one_line(argv, message, capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        main(argv + ["--out", str(tmp_path)])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "error: " in err[-1] and message in err[-1]
    assert not (tmp_path / "logs").exists()


def test_resume_on_results_of_another_budget_fails_with_one_line(capsys, tmp_path):
    (tmp_path / "parts").mkdir()
    (tmp_path / "parts" / "budget.json").write_text(Budget(iterations=99, num_envs=4, seeds=(1,), device="cpu").to_json())
    with pytest.raises(SystemExit) as exc:
        main(["--smoke", "--device", "cpu", "--resume", "--out", str(tmp_path)])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "--resume: " in err[-1] and "iterations: 99 there, 2 now" in err[-1]
    assert not (tmp_path / "logs").exists()  # nothing trained


def test_iterations_from_the_final_checkpoint_name(tmp_path):
    assert iterations_run(tmp_path / "model_0.pt") == 1
    assert iterations_run(tmp_path / "model_299.pt") == 300
    with pytest.raises(ValueError, match="model_<iteration>.pt"):
        iterations_run(tmp_path / "policy.pt")


def test_training_table_lists_every_run():
    runs = {"biped_jump/1": {"task": "biped_jump", "seed": 1, "iterations": 42, "train_s": 61.26},
            "biped_jump_direct/1": {"task": "biped_jump_direct", "seed": 1}}  # results.json written before the table
    lines = training_table({"runs": runs})
    assert "| biped_jump | 1 | 42 | 61.3 |" in lines and "| biped_jump_direct | 1 | - | - |" in lines


@pytest.mark.slow
def test_a_failing_worker_is_named_and_no_further_unit_starts(tmp_path):
    b = Budget(iterations=1, num_envs=2, seeds=(1,), eval_envs=2, eval_seconds=1.0, device="no_such_device")
    with pytest.raises(UnitFailed, match=r"unit biped_jump/1 failed \(exit code 1\)"):
        run_parallel(b, tmp_path, jobs=1, progress=lambda m: None)
    assert "no_such_device" in part_path(tmp_path, "biped_jump", 1, ".log").read_text()  # failed for this reason
    assert not part_path(tmp_path, "biped_jump_static", 1, ".log").exists()


@pytest.mark.slow
def test_two_concurrent_workers_with_a_time_budget(tmp_path):
    # The smallest honest run of the subprocess path: two units of the same task at once (same experiment folder,
    # started within the same second), 2 iterations asked and a budget far below one iteration's time, so every
    # training must stop after iteration 0. (A whole run_experiments(jobs=2) takes 3 workers, ~30 s on 2 cores.)
    b = Budget(iterations=2, num_envs=2, seeds=(1, 2), eval_envs=2, eval_seconds=1.0, device="cpu", max_time_s=1e-3)
    lines: list[str] = []
    got = run_parallel(b, tmp_path, jobs=2, progress=lines.append, only=[("biped_jump", 1), ("biped_jump", 2)])
    assert [(u.task, u.seed) for u in got] == [("biped_jump", 1), ("biped_jump", 2)]
    run_dirs = [u.entry["run_dir"] for u in got]
    assert len(set(run_dirs)) == 2 and all(d.startswith(str(tmp_path / "logs" / "biped_jump"))
                                           for d in run_dirs)
    for u in got:
        assert u.entry["iterations"] == 1 and u.entry["train_s"] > 0 and u.close_loop is None, u.key
        assert {"apex_gain", "falls"} <= set(u.entry["model"]) and {"apex_gain", "falls"} <= set(u.entry["plant"])
        assert any(line == f"[{u.key}] Learning iteration 0/2" for line in lines), u.key
        assert f"[{u.key}] [train] stopping after iteration 0: time budget" in lines, u.key
    assert got[0].rollouts is not None and got[0].rollouts[1].channels["q"].shape[1] == 2  # first seed: figures
    assert got[1].rollouts is None
    assert not part_path(tmp_path, "biped_jump_static", 1).exists()


def test_default_out_is_under_the_log_root(monkeypatch, capsys, tmp_path):
    """Without --out the results go to <log root>/experiments, the log root as for train.py
    ($LEGGED_TENDON_LOG_ROOT here): a log root that is a file is named in the --out error."""
    root = tmp_path / "root"
    root.write_text("not a folder")
    monkeypatch.setenv("LEGGED_TENDON_LOG_ROOT", str(root))
    with pytest.raises(SystemExit) as exc:
        main(["--smoke", "--device", "cpu"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert f"--out: {root / 'experiments'}: a parent is not a folder" in err
