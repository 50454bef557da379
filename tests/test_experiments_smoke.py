"""The experiments pipeline on a tiny CPU budget: 3 tasks trained, evaluated on model and plant,
report written with every table and figure; the plant really differs from the model.

Every policy must fit the plant's env (same observation widths as its training env, whatever the
chain model: the critic's actuator_params term covers the robot's tendon joints in both).
"""

import json

import pytest

from legged_tendon.studies.budget import PLANT, REPORT_METRICS, TASKS, Budget
from legged_tendon.studies.experiments import run_experiments
from legged_tendon.studies.results_report import summary, write_report

pytestmark = pytest.mark.slow



@pytest.mark.parametrize("task", TASKS)
def test_every_policy_fits_the_plant_env(task):
    from legged_tendon.envs.registry import make_env

    widths = []
    for over in ({}, PLANT):
        env, _ = make_env(task, {"env.num_envs": 1, **over}, device="cpu")
        widths.append({g: int(v.shape[1]) for g, v in env.get_observations().items()})
    assert widths[0] == widths[1]


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("exp")
    return out, run_experiments(_budget(), out, progress=lambda m: None)


def _budget(**over) -> Budget:
    return Budget(**{"iterations": 1, "num_envs": 2, "seeds": (1,), "eval_envs": 2, "eval_seconds": 1.0,
                     "device": "cpu", **over})


def test_every_task_trained_and_evaluated(results):
    out, res = results
    assert sorted(r["task"] for r in res["runs"].values()) == sorted(TASKS)
    for r in res["runs"].values():
        for where in ("model", "plant"):
            assert set(REPORT_METRICS) <= set(r[where])
    saved = json.loads((out / "results.json").read_text())
    assert saved["budget"]["iterations"] == 1
    assert {"command", "hardware", "packages", "git_commit", "date"} <= set(saved["provenance"])


def test_plant_changes_the_dynamics(results):
    _, res = results
    r = res["runs"]["biped_jump/1"]
    assert r["model"]["peak_joint_power"] != r["plant"]["peak_joint_power"]


def test_report_has_tables_claims_and_figures(results):
    out, res = results
    path = write_report(res, out / "results.md", "cmd", "hw")
    text = path.read_text()
    for title in ("On the training model", "On the plant", "Drop from model to plant", "claims hold"):
        assert title in text
    for rel in res["figures"].values():
        assert (out / rel).stat().st_size > 10_000
    s = summary(res)
    assert s["biped_jump"]["drop"]["peak_joint_power"][0] == pytest.approx(
        s["biped_jump"]["plant"]["peak_joint_power"][0] - s["biped_jump"]["model"]["peak_joint_power"][0])


def test_plant_preset_is_documented_in_report(results):
    out, res = results
    text = write_report(res, out / "r2.md", "cmd", "hw").read_text()
    for k, v in PLANT.items():
        assert f"`{k}={v}`" in text
    assert res["budget"]["plant"] == PLANT


def test_every_unit_trained_on_its_own_model(results):
    """Training used each task's own actuator model (no plant file); the plant only in evaluation."""
    _, res = results
    from pathlib import Path

    models = {}
    for r in res["runs"].values():
        env_cfg = json.loads((Path(r["run_dir"]) / "env_cfg.json").read_text())
        assert env_cfg["actuator"]["file"] is None, r["task"]
        models[r["task"]] = env_cfg["actuator"]["model"]
        assert r["iterations"] == 1
    assert models["biped_jump"] == "coupled" and models["biped_jump_direct"] == "direct"


def _comparable(res: dict) -> dict:
    return {k: v for k, v in res.items() if k not in ("wall_clock_s", "provenance")}


def test_resume_reuses_every_finished_unit(results, monkeypatch):
    import legged_tendon.studies.experiments as ex

    out, res = results
    monkeypatch.setattr(ex, "run_unit", lambda *a, **k: pytest.fail("a finished unit ran again"))
    msgs = []
    again = ex.run_experiments(_budget(), out, progress=msgs.append, resume=True)
    assert _comparable(again) == _comparable(json.loads(json.dumps(res)))
    assert any("3 of 3 units already done" in m for m in msgs)


def test_resume_runs_only_the_missing_unit(results, monkeypatch):
    import legged_tendon.studies.experiments as ex
    from legged_tendon.studies.jobs import part_path, read_part

    out, res = results
    path = part_path(out, "biped_jump_static", 1)
    saved = read_part(path)
    path.unlink()
    calls = []

    def fake(task, seed, b, out_, progress):
        calls.append((task, seed))
        return saved

    monkeypatch.setattr(ex, "run_unit", fake)
    again = ex.run_experiments(_budget(), out, progress=lambda m: None, resume=True)
    assert calls == [("biped_jump_static", 1)] and path.is_file()
    assert again["runs"] == json.loads(json.dumps(res["runs"]))


def test_resume_refuses_results_of_another_budget(results):
    out, _ = results
    with pytest.raises(ValueError, match=r"iterations: 1 there, 2 now"):
        run_experiments(_budget(iterations=2), out, progress=lambda m: None, resume=True)
