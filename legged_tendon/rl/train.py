"""The one training entry point, ``train_task`` (scripts/train.py, the experiments and the closed loop call it)."""

from __future__ import annotations

import os
import random
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from legged_tendon.envs.base.config import resolve
from legged_tendon.envs.base.legged_robot_config import runner_dict
from legged_tendon.envs.registry import get_task
from legged_tendon.rl.runner import Runner, save_configs
from legged_tendon.rl.runs import CheckpointError, clean_experiment_tmp, load_checkpoint, new_run_dir


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def distributed_rank(distributed: bool) -> tuple[int, int, int]:
    """(global rank, local rank, world size) from torchrun's variables when ``distributed``."""
    if not distributed:
        return 0, 0, 1
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world < 2:
        raise SystemExit("--distributed: start with torchrun --nproc_per_node=N (WORLD_SIZE is not > 1)")
    return int(os.environ.get("RANK", "0")), int(os.environ.get("LOCAL_RANK", "0")), world


def _remove_fresh_run_dir(run_dir: Path) -> None:
    """Undo ``new_run_dir`` + ``save_configs`` (before any training wrote into it)."""
    for name in ("env_cfg.json", "train_cfg.json", "args.json"):
        (run_dir / name).unlink(missing_ok=True)
    try:
        run_dir.rmdir()
    except OSError:
        pass  # something else is in it: leave it


def train_task(task: str, *, device: str, num_envs: int | None = None, seed: int | None = None,
               iterations: int | None = None, env_overrides: Mapping[str, Any] | None = None,
               train_overrides: Mapping[str, Any] | None = None, log_root: Path | None = None,
               run_name: str | None = None, experiment_name: str | None = None, resume_from: Path | None = None,
               max_time_s: float | None = None, distributed: bool = False, record: Mapping[str, Any] | None = None,
               progress: Any = print) -> Path:
    """Train ``task`` and return its run folder (None on the non-zero ranks of a distributed run).

    Args:
        task: registered task name.
        device: "cpu" or "cuda[:N]" (under torchrun each rank uses cuda:<LOCAL_RANK>).
        num_envs, seed, iterations: override the configs' env count, seed and ``runner.max_iterations``.
        env_overrides, train_overrides: dotted-key config overrides (checked against the config classes).
        log_root: folder holding ``<experiment>/<run>`` (default: the repository's logs/).
        run_name, experiment_name: run folder suffix and experiment folder.
        resume_from: a checkpoint to start from (weights, optimizer and iteration counter); ``iterations``
            more iterations are then run (model_<it+1>.pt ... in the new run folder). It is loaded before the
            run folder is created: a checkpoint that does not load raises CheckpointError (naming the
            file) and leaves no run folder.
        max_time_s: wall-clock budget of the learning loop, s.
        distributed: data-parallel over torchrun ranks.
        record: extra entries for the run's args.json (e.g. the command line).
        progress: callable(str) for one-line status messages.

    Stale temporaries of interrupted writes (``*.tmp``) in the experiment's run folders are removed first,
    each with a warning on stderr (``runs.clean_stray_tmp``).
    """
    t0 = time.time()
    rank, local_rank, world = distributed_rank(distributed)
    if world > 1 and device.startswith("cuda"):
        device = f"cuda:{local_rank}"
    t = get_task(task)
    env_over = dict(env_overrides or {})
    if num_envs is not None:
        env_over["env.num_envs"] = int(num_envs)
    env_cfg = resolve(t.env_cfg, env_over)
    train_over = dict(train_overrides or {})
    if seed is not None:
        train_over["seed"] = int(seed)
    if iterations is not None:
        train_over["runner.max_iterations"] = int(iterations)
    if run_name:
        train_over["runner.run_name"] = run_name
    if experiment_name:
        train_over["runner.experiment_name"] = experiment_name
    train_cfg = resolve(t.train_cfg, train_over)
    resume_iter = None
    if resume_from is not None:
        resume_iter = int(load_checkpoint(Path(resume_from))["iter"])  # CheckpointError before anything is built
    run_seed = int(train_cfg.seed) + rank
    seed_everything(run_seed)
    env = t.env_class(env_cfg, device=device, seed=run_seed)
    runner_cfg = runner_dict(train_cfg)
    runner_cfg["seed"] = run_seed
    run_dir = None
    if rank == 0:
        clean_experiment_tmp(train_cfg.runner.experiment_name, log_root)
        run_dir = new_run_dir(train_cfg.runner.experiment_name, train_cfg.runner.run_name, log_root)
        save_configs(run_dir, task, env_cfg, runner_cfg,
                     {"task": task, "device": device, "num_envs": env.num_envs, "seed": run_seed,
                      "iterations": int(train_cfg.runner.max_iterations), "env_overrides": env_over,
                      "train_overrides": train_over, "resume_from": str(resume_from) if resume_from else None,
                      "resume_iteration": resume_iter, "max_time_s": max_time_s, "world_size": world,
                      **dict(record or {})})
    runner = Runner(env, runner_cfg, str(run_dir) if run_dir else None, device=device)
    if resume_from is not None:
        progress(f"[train] resuming from {resume_from} (iteration {resume_iter}; continuing at {resume_iter + 1})")
        try:
            runner.load(str(resume_from), map_location=device)
        except Exception as exc:  # noqa: BLE001 - loads, but does not fit this config (network sizes, obs widths)
            if run_dir is not None:
                _remove_fresh_run_dir(run_dir)
            reason = " ".join(str(exc).split())[:200]
            raise CheckpointError(f"{resume_from}: does not fit this task's networks/config: {reason}") from None
    iters = int(train_cfg.runner.max_iterations)
    progress(f"[train] task={task} envs={env.num_envs} device={device} iterations={iters} -> {run_dir}")
    runner.learn(iters, init_at_random_ep_len=True, max_time_s=max_time_s)
    progress(f"[train] done in {time.time() - t0:.1f} s; checkpoints in {run_dir}")
    if getattr(runner, "is_distributed", False):
        import torch.distributed as dist

        dist.barrier()
        dist.destroy_process_group()
    return run_dir
