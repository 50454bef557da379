"""The experiments pipeline on a tiny CPU budget: 3 tasks trained, evaluated on model and plant,
report written with every table and figure; the plant really differs from the model."""

import json

import pytest

from legged_tendon.studies.experiments import PLANT, REPORT_METRICS, TASKS, Budget, run_experiments
from legged_tendon.studies.results_report import summary, write_report

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("exp")
    b = Budget(iterations=1, num_envs=2, seeds=(1,), eval_envs=2, eval_seconds=1.0, device="cpu")
    return out, run_experiments(b, out, progress=lambda m: None)


def test_every_task_trained_and_evaluated(results):
    out, res = results
    assert sorted(r["task"] for r in res["runs"].values()) == sorted(TASKS)
    for r in res["runs"].values():
        for where in ("model", "plant"):
            assert set(REPORT_METRICS) <= set(r[where])
    assert json.loads((out / "results.json").read_text())["budget"]["iterations"] == 1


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
    for k in PLANT:
        assert k in text
