"""The experiments report: verdicts by Welch's t-test over seeds, figure paths relative to the report, and the
re-render CLI (no training: synthetic results)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from legged_tendon.studies import results_report as rr
from legged_tendon.studies.budget import PLANT, REPORT_METRICS, TASKS


def _results(apex: dict[str, list[float]]) -> dict:
    """Synthetic results: every metric 1.0 except the apex gain per task and seed."""
    runs = {}
    for task, values in apex.items():
        for seed, v in enumerate(values, start=1):
            m = {k: 1.0 for k in REPORT_METRICS}
            m["apex_gain"] = v
            runs[f"{task}/{seed}"] = {"task": task, "seed": seed, "model": dict(m), "plant": dict(m),
                                      "iterations": 10, "train_s": 1.0}
    n = len(next(iter(apex.values())))
    return {"runs": runs, "wall_clock_s": 60.0, "figures": {"fig": "img/f.png"},
            "budget": {"iterations": 10, "num_envs": 4, "seeds": list(range(1, n + 1)), "eval_envs": 2,
                       "eval_seconds": 1.0, "plant": dict(PLANT), "max_time_s": None}}


@pytest.mark.parametrize("a,b,n,lower,word,sig", [
    ((1.0, 0.1), (2.0, 0.1), 3, True, "better", "significant"),
    ((1.0, 0.6), (2.0, 0.6), 3, True, "better", "not significant"),
    ((1.0, 0.1), (2.0, 0.1), 3, False, "worse", "significant"),
    ((2.0, 0.0), (2.0, 0.0), 3, False, "equal", "not significant"),
])
def test_compare_verdicts_by_welch(a, b, n, lower, word, sig):
    from scipy import stats

    # the reference: scipy's Welch test from the same summary statistics (sample std = population std * sqrt(n/(n-1)))
    c = (n / (n - 1)) ** 0.5
    ref = stats.ttest_ind_from_stats(a[0], a[1] * c, n, b[0], b[1] * c, n, equal_var=False).pvalue if a[1] + b[1] else 1.0
    text = rr.compare(a, b, n, lower)
    assert text.startswith(f"{word} ({sig}, Welch p = "), text
    assert float(text.split("p = ")[1].split(",")[0]) == pytest.approx(ref, rel=0.05)


def test_welch_by_hand():
    # (1.0, 0.1) vs (2.0, 0.1), 3 seeds: sample variances 0.015, se = 0.1, t = -10, Welch dof = 4
    t, p = rr.welch((1.0, 0.1), (2.0, 0.1), 3)
    assert t == pytest.approx(-10.0)
    assert p == pytest.approx(0.000562, rel=0.01)  # 2 * (1 - F_t4(10)) from a t table
    assert rr.compare((1.0, 0.0), (2.0, 0.0), 1, True) == "better (1 seed: no seed spread to judge the gap by)"


def test_claims_use_a_significance_test():
    res = _results({"biped_jump": [0.30, 0.31, 0.29], "biped_jump_static": [0.10, 0.11, 0.09],
                    "biped_jump_direct": [0.0, 0.5, 0.25]})
    c = rr.claims(rr.summary(res), n_seeds=3)
    claim2 = next(x for x in c if x.startswith("Claim 2"))
    claim1 = next(x for x in c if x.startswith("Claim 1"))
    assert "apex gain 0.300 +- 0.008 m (ours) vs 0.100 +- 0.008 m (static): ours better (significant" in claim2
    assert "(direct): ours better (not significant" in claim1


def test_report_figure_paths_are_relative_to_the_report(tmp_path: Path):
    res = _results({t: [0.2, 0.3] for t in TASKS})
    out = tmp_path / "exp"
    (out / "img").mkdir(parents=True)
    doc = tmp_path / "docs" / "results.md"
    doc.parent.mkdir()
    text = rr.write_report(res, doc, "cmd", "hw", fig_root=out).read_text()
    assert "![fig](../exp/img/f.png)" in text
    assert "![fig](img/f.png)" in rr.write_report(res, out / "results.md", "cmd", "hw").read_text()


def test_rerender_cli(tmp_path: Path, capsys):
    res = _results({t: [0.2] for t in TASKS})
    src = tmp_path / "results.json"
    src.write_text(json.dumps(res))
    assert rr.main([str(src), "--command", "python x.py --seeds 1", "--hardware", "test box"]) == 0
    text = (tmp_path / "results.md").read_text()
    assert "Command: `python x.py --seeds 1`" in text and "Hardware: test box" in text
    assert "1 seed: no seed spread" in text
    assert "`actuator.file=plant_hidden_effects.toml`" in text  # the plant is named in the report
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"runs": {}}))
    assert rr.main([str(bad)]) == 2
    assert "no 'budget' entry" in capsys.readouterr().err
    assert rr.main([str(tmp_path / "missing.json")]) == 2
