"""The step check compares like with like: both envs in MuJoCo-Warp's deterministic mode, the graph against
the same step without it.

The class of bug behind the old graph-vs-eager alarm: on the GPU two *identical* eager runs differ in the
solver's default mode (its contact slots come from atomic counters), so a check that compares two runs
without the deterministic mode reports a mismatch that no optimisation caused. These tests pin the
plumbing that prevents it (the option reaches the solver, the check turns it on, the pairs are the
intended ones, each benchmark row is judged by its own tolerance)."""

from __future__ import annotations

import pytest
import warp as wp

from legged_tendon.envs.consistency import compare_envs, default_tol, pair_overrides
from legged_tendon.envs.registry import make_env
from legged_tendon.scripts.benchmark_env import check_failures
from legged_tendon.scripts.check_step import check

BASE = {"env.num_envs": 2, "domain_rand.push_robots": False}


def _solver_modes(env) -> tuple:
    import mujoco_warp

    s = env.worlds.solver
    return s._deterministic, mujoco_warp.DeterminismType(int(s.mjw_model.opt.deterministic))


def test_sim_deterministic_reaches_the_mujoco_warp_model():
    import mujoco_warp

    det, _ = make_env("biped_jump", {**BASE, "sim.deterministic": True}, device="cpu")
    plain, _ = make_env("biped_jump", BASE, device="cpu")
    assert _solver_modes(det) == (wp.DeterministicMode.RUN_TO_RUN, mujoco_warp.DeterminismType.ALL)
    assert _solver_modes(plain) == (wp.DeterministicMode.NOT_GUARANTEED, mujoco_warp.DeterminismType.NONE)
    # the mode changes the order of the work, not the physics: same trajectory on the (serial) CPU
    d = compare_envs(det, plain, steps=4)
    assert d.obs < 1e-4 and d.dones == 0


def test_check_step_runs_both_envs_deterministic_by_default(monkeypatch):
    seen = []
    from legged_tendon.envs import registry

    real = registry.make_env

    def spy(task, overrides, device=None, **kw):
        seen.append(dict(overrides))
        return real(task, overrides, device=device, **kw)

    monkeypatch.setattr(registry, "make_env", spy)
    ok, text = check("biped_jump", 2, "cpu", 2, False, 1e-5)
    assert ok and "solver deterministic" in text
    assert len(seen) == 2 and all(o["sim.deterministic"] is True for o in seen)
    ok, text = check("biped_jump", 2, "cpu", 2, False, 1e-5, pair="eager", deterministic=False)
    assert ok and "default (atomic)" in text and seen[-1]["sim.deterministic"] is False


def test_pairs_compare_the_capture_alone_or_compile_against_eager():
    fast, ref = pair_overrides("optimised", True, True)
    assert fast == {"sim.graph_post_physics": True, "sim.compile_post_physics": True}
    assert ref == {"sim.graph_post_physics": False, "sim.compile_post_physics": True}  # same kernels, no graph
    fast, ref = pair_overrides("optimised", False, "auto")
    assert fast["sim.compile_post_physics"] == "auto" and ref["sim.compile_post_physics"] is False
    fast, ref = pair_overrides("eager", True, True)
    assert fast == ref == {"sim.graph_post_physics": False, "sim.compile_post_physics": False}
    with pytest.raises(ValueError, match="pair"):
        pair_overrides("graph", True, True)


def test_tolerance_is_tight_where_both_envs_run_the_same_kernels():
    assert default_tol(graph=True, compiled=True) == 1e-5
    assert default_tol(graph=True, compiled=False) == 1e-5
    assert default_tol(graph=False, compiled=True) == 1e-3
    assert default_tol(graph=False, compiled=False) == 1e-5


def test_benchmark_judges_each_row_by_its_own_tolerance():
    row = lambda diff, tol, dones=0: {"device": "cuda:0", "envs": 8, "check": "...", "check_obs_diff": diff,
                                      "check_done_mismatch": dones, "check_tol": tol}
    assert check_failures([row(5e-4, 1e-3)]) == []
    bad = check_failures([row(5e-4, 1e-5), row(0.0, 1e-5, dones=1), {"envs": 8}])
    assert len(bad) == 2 and "allowed 1e-05" in bad[0] and "1 done mismatches" in bad[1]
    assert check_failures([row(5e-4, 1e-3)], tol=1e-4) != []  # --tol overrides every row
