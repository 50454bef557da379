"""The optimised step must compute what the eager step computes; the check that says so must be able to fail.

On the CPU there is no post-physics CUDA graph, but torch.compile and the warm-up/restore that both
optimisations use run here. The GPU runs the same check with the graph (scripts/check_step.py)."""

from __future__ import annotations

import pytest
import torch

from legged_tendon.envs.consistency import compare_envs, term_slices
from legged_tendon.envs.registry import make_env

BASE = {"env.num_envs": 6, "domain_rand.push_robots": False}


def _env(**over):
    return make_env("biped_jump", {**BASE, **over}, device="cpu")[0]


def test_two_envs_from_construction_agree_exactly_through_resets():
    d = compare_envs(_env(), _env(), steps=25)
    assert d.resets > 0  # the window crosses the time limit: the reset path ran
    assert d.obs == 0.0 and d.reward == 0.0 and d.dones == 0 and d.ok(0.0)


def test_the_check_names_the_term_that_differs():
    b = _env()
    orig = b._obs_phase
    b._obs_phase = lambda: orig() + 1e-3  # a term that computes something else
    d = compare_envs(_env(), b, steps=3)
    assert not d.ok(1e-5)
    assert d.per_term["phase"] == pytest.approx(1e-3, rel=1e-3)
    assert d.first_step == {"phase": 1}
    assert all(v == 0.0 for k, v in d.per_term.items() if k != "phase")


def test_a_snapshot_that_misses_the_random_pool_is_caught():
    """The class of bug behind a false graph-vs-eager alarm: restoring joint state but not the random
    numbers its reset draws from gives another episode start."""
    a, b = _env(), _env()
    a.pool.refresh()  # a used its random pool since construction ...
    a._restore(a._snapshot())  # ... and a restore of q, qd and episode lengths cannot undo that
    assert not compare_envs(a, b, steps=2, near_timeout=False).ok(0.0)


def test_step_runs_exactly_its_phases():
    env = _env()
    names = [nm for nm, _ in env.step_phases(torch.zeros(6, env.num_actions))]
    assert names == ["pre", "physics", "post", "outputs"]
    ref = _env()
    a = 0.3 * torch.ones(6, env.num_actions)
    out = None
    for _, fn in env.step_phases(a):
        out = fn()
    obs, rew, done, _ = ref.step(a)
    assert torch.equal(out[0]["critic"], obs["critic"]) and torch.equal(out[1], rew) and torch.equal(out[2], done)


@pytest.mark.slow
def test_compiled_post_physics_matches_eager():
    fast = _env(**{"sim.compile_post_physics": True})
    assert fast.post_compiled
    ref = _env()
    # the compile warm-up (run, then restore) leaves no trace: the first steps agree, resets included
    d = compare_envs(fast, ref, steps=25)
    assert d.resets > 0
    assert d.ok(1e-4), d.format()
    assert set(d.per_term) == set(term_slices(ref))
