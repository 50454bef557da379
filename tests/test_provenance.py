"""Provenance records: command, code version, machine and package versions in results files and reports."""

from __future__ import annotations

import json
import subprocess

from legged_tendon import REPO_ROOT
from legged_tendon.utils.provenance import format_provenance, provenance


def test_provenance_names_command_commit_machine_and_versions():
    p = provenance(["legged_tendon/scripts/experiments.py", "--smoke"], device="cpu")
    assert p["command"].endswith("legged_tendon/scripts/experiments.py --smoke")
    head = subprocess.run(["git", "-C", str(REPO_ROOT), "rev-parse", "HEAD"], capture_output=True, text=True,
                          check=False).stdout.strip()
    if head:  # a git checkout (CI clones one)
        assert p["git_commit"] == head and isinstance(p["git_dirty"], bool)
    assert {"torch", "warp-lang", "newton", "numpy"} <= set(p["packages"])
    assert "CPU cores" in p["hardware"] and p["date"][:4].isdigit()
    text = format_provenance(p)
    assert "Command: `" in text and "Hardware:" in text and "torch " in text
    json.dumps(p)  # serialisable into results.json


def test_results_report_prints_the_recorded_provenance(tmp_path):
    from legged_tendon.studies import results_report

    src = REPO_ROOT / "docs" / "results.json"
    results = json.loads(src.read_text())
    results["provenance"] = provenance(["experiments.py", "--seeds", "1"])
    (tmp_path / "results.json").write_text(json.dumps(results))
    assert results_report.main([str(tmp_path / "results.json"), "--report", str(tmp_path / "r.md")]) == 0
    md = (tmp_path / "r.md").read_text()
    assert "experiments.py --seeds 1" in md and results["provenance"]["hardware"] in md
    assert "(not recorded)" not in md
