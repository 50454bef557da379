"""Runner.learn stops cleanly on a wall-clock budget or SIGTERM, after a whole iteration, with a checkpoint."""

from __future__ import annotations

import os
import signal

import pytest
import torch

from legged_tendon.rl.runs import find_checkpoint
from legged_tendon.rl.train import build
from legged_tendon.utils.cli import base_parser, check_args

pytestmark = [pytest.mark.filterwarnings("ignore:`torch.jit.*:DeprecationWarning")]


def _build(tmp_path, iterations: int):
    ap = base_parser("test")
    args = check_args(ap, ap.parse_args(["--task", "biped_jump", "--num_envs", "4", "--device", "cpu",
                                         "--max_iterations", str(iterations), "--run_name", "budget"]))
    return build(args, tmp_path)


def _iterations_run(runner) -> list[int]:
    done = []
    update = runner.alg.update

    def counted():
        done.append(1)
        return update()

    runner.alg.update = counted
    return done


def test_time_budget_stops_after_one_iteration(tmp_path):
    runner, env, run_dir, iters = _build(tmp_path, 50)
    done = _iterations_run(runner)
    runner.learn(iters, max_time_s=1e-6)
    assert len(done) == 1 and runner.stop_reason == "time budget"
    ckpt = find_checkpoint(run_dir, None)
    assert ckpt.name == "model_0.pt"
    assert torch.load(ckpt, weights_only=False)["iter"] == 0


def test_sigterm_stops_after_the_iteration_and_restores_handler(tmp_path):
    runner, env, run_dir, iters = _build(tmp_path, 50)
    before = signal.getsignal(signal.SIGTERM)
    update = runner.alg.update
    calls = []

    def update_then_terminate():
        calls.append(1)
        if len(calls) == 2:
            os.kill(os.getpid(), signal.SIGTERM)
        return update()

    runner.alg.update = update_then_terminate
    runner.learn(iters)
    assert len(calls) == 2 and runner.stop_reason == "SIGTERM"
    assert find_checkpoint(run_dir, None).name == "model_1.pt"
    assert signal.getsignal(signal.SIGTERM) is before


def test_without_budget_all_iterations_run(tmp_path):
    runner, env, run_dir, iters = _build(tmp_path, 3)
    done = _iterations_run(runner)
    runner.learn(iters, max_time_s=3600.0)
    assert len(done) == 3 and runner.stop_reason is None
    assert find_checkpoint(run_dir, None).name == "model_2.pt"


def test_bad_budget_rejected(tmp_path):
    runner, env, run_dir, iters = _build(tmp_path, 3)
    with pytest.raises(ValueError, match="max_time_s"):
        runner.learn(iters, max_time_s=0.0)
