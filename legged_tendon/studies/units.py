"""One (task, seed) unit of the experiments: train, evaluate on the training model and on the plant, and
(for the paper's method) close the loop."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from legged_tendon.rl.play import eval_overrides, evaluate
from legged_tendon.rl.runs import find_checkpoint
from legged_tendon.rl.train import train_task
from legged_tendon.studies import closed_loop as loop
from legged_tendon.studies.budget import CLOSE_LOOP_TASK, Budget, UnitResult, iterations_run


def loop_config(b: Budget) -> loop.LoopConfig:
    """The close-loop settings of a budget."""
    return loop.LoopConfig(iterations=b.close_loop_iterations or b.iterations, num_envs=b.num_envs,
                           eval_envs=b.eval_envs, eval_seconds=b.eval_seconds, id_envs=b.close_loop_envs,
                           id_seconds=b.eval_seconds, device=b.device)


def _train(task: str, seed: int, b: Budget, log_root: Path) -> Path:
    # The run folder is log_root/<task's experiment_name>/<stamp>_exp_s<seed>: the experiment name differs per
    # task and the run name per seed, so concurrent units never share a folder even within the same second.
    return train_task(task, device=b.device, num_envs=b.num_envs, seed=seed, iterations=b.iterations,
                      env_overrides=dict(b.env_overrides), log_root=log_root, run_name=f"exp_s{seed}",
                      max_time_s=b.max_time_s)


def run_unit(task: str, seed: int, b: Budget, out: Path, progress: Callable[[str], None] = print) -> UnitResult:
    """Train one (task, seed), evaluate it on the model and on the plant, close the loop if the budget says so."""
    progress(f"[experiments] train {task} seed {seed} ({b.iterations} it x {b.num_envs} envs"
             + (f", at most {b.max_time_s:g} s" if b.max_time_s else "") + ")")
    t0 = time.time()
    run_dir = _train(task, seed, b, out / "logs")
    train_s = time.time() - t0
    ckpt = find_checkpoint(run_dir)
    ev = {**b.env_overrides, **eval_overrides(b.eval_envs, nominal=True)}
    m_model, ro_model, _, _ = evaluate(task, run_dir, ckpt, ev, b.device, b.eval_seconds, seed)
    m_plant, ro_plant, _, _ = evaluate(task, run_dir, ckpt, {**ev, **b.plant}, b.device, b.eval_seconds, seed)
    entry = {"task": task, "seed": seed, "run_dir": str(run_dir), "model": m_model, "plant": m_plant,
             "iterations": iterations_run(ckpt), "train_s": train_s}
    closed = None
    if b.close_loop and task == CLOSE_LOOP_TASK:
        progress(f"[experiments] close the loop: {task} seed {seed}")
        closed = loop.close_loop(task, run_dir, ckpt, b.plant, loop_config(b), out / "close_loop" / f"{task}_s{seed}",
                                 seed=seed, original={"model": m_model, "plant": m_plant}, progress=progress)
    return UnitResult(task, seed, entry, closed, (ro_model, ro_plant) if seed == b.seeds[0] else None)
