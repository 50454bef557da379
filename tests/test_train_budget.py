"""train_task's learning loop stops cleanly on a wall-clock budget or SIGTERM, after a whole iteration, with a
checkpoint (the Runner is wrapped to count the PPO updates and keep the runner)."""

from __future__ import annotations

import os
import signal

import pytest
import torch

import legged_tendon.rl.train as train_mod
from legged_tendon.rl.runs import find_checkpoint
from legged_tendon.rl.train import train_task

pytestmark = [pytest.mark.filterwarnings("ignore:`torch.jit.*:DeprecationWarning")]


@pytest.fixture
def counted(monkeypatch):
    """Runs ``train_task`` on 4 CPU envs; returns (run_dir, runner, number of PPO updates).
    ``on_update(n)`` is called before the n-th update."""
    made = []
    hook = {"on_update": None}

    class Counting(train_mod.Runner):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            self.updates = 0
            update = self.alg.update

            def counted_update():
                self.updates += 1
                if hook["on_update"] is not None:
                    hook["on_update"](self.updates)
                return update()

            self.alg.update = counted_update
            made.append(self)

    monkeypatch.setattr(train_mod, "Runner", Counting)

    def run(tmp_path, iterations: int, on_update=None, **kw):
        hook["on_update"] = on_update
        run_dir = train_task("biped_jump", device="cpu", num_envs=4, iterations=iterations, log_root=tmp_path,
                             run_name="budget", progress=lambda s: None, **kw)
        return run_dir, made[-1], made[-1].updates

    return run


def test_time_budget_stops_after_one_iteration(tmp_path, counted):
    run_dir, runner, updates = counted(tmp_path, 50, max_time_s=1e-6)
    assert updates == 1 and runner.stop_reason == "time budget"
    ckpt = find_checkpoint(run_dir, None)
    assert ckpt.name == "model_0.pt" and sorted(p.name for p in run_dir.glob("model_*.pt")) == ["model_0.pt"]
    assert torch.load(ckpt, weights_only=False)["iter"] == 0


def test_sigterm_stops_after_the_iteration_and_restores_handler(tmp_path, counted):
    before = signal.getsignal(signal.SIGTERM)

    def terminate_on_second(n):
        if n == 2:
            os.kill(os.getpid(), signal.SIGTERM)

    run_dir, runner, updates = counted(tmp_path, 50, on_update=terminate_on_second)
    assert updates == 2 and runner.stop_reason == "SIGTERM"
    assert find_checkpoint(run_dir, None).name == "model_1.pt"
    assert signal.getsignal(signal.SIGTERM) is before


def test_without_budget_all_iterations_run(tmp_path, counted):
    run_dir, runner, updates = counted(tmp_path, 3, max_time_s=3600.0)
    assert updates == 3 and runner.stop_reason is None
    assert find_checkpoint(run_dir, None).name == "model_2.pt"


def test_bad_budget_rejected(tmp_path, counted):
    with pytest.raises(ValueError, match="max_time_s"):
        counted(tmp_path, 3, max_time_s=0.0)
