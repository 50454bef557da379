"""Every entry point sets Warp's log level to warnings (no banner, no per-module load lines)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
import warp as wp

from legged_tendon.utils.warp_log import VERBOSE_VAR, quiet_warp

SCRIPTS = Path(__file__).resolve().parent.parent / "legged_tendon" / "scripts"


@pytest.fixture
def log_level():
    old = wp.config.log_level
    wp.config.log_level = wp.LOG_INFO
    yield
    wp.config.log_level = old


def test_quiet_warp_sets_warnings(log_level, monkeypatch):
    monkeypatch.delenv(VERBOSE_VAR, raising=False)
    quiet_warp()
    assert wp.config.log_level == wp.LOG_WARNING


def test_verbose_variable_keeps_warps_output(log_level, monkeypatch):
    monkeypatch.setenv(VERBOSE_VAR, "1")
    quiet_warp()
    assert wp.config.log_level == wp.LOG_INFO


@pytest.mark.parametrize("script", sorted(p.name for p in SCRIPTS.glob("*.py") if p.name != "__init__.py"))
def test_every_entry_point_calls_quiet_warp_first_in_main(script):
    tree = ast.parse((SCRIPTS / script).read_text())
    mains = [n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "main"]
    assert mains, f"{script}: no main()"
    calls = [n.value.func.id for n in mains[0].body[:3]
             if isinstance(n, ast.Expr) and isinstance(n.value, ast.Call) and isinstance(n.value.func, ast.Name)]
    assert "quiet_warp" in calls, f"{script}: main() does not start with quiet_warp()"
