"""Training entry point as a function (scripts/train.py is a thin wrapper)."""

from __future__ import annotations

import argparse
import random
import time
from pathlib import Path

import numpy as np
import torch

from legged_tendon.envs.base.config import resolve
from legged_tendon.envs.base.legged_robot_config import runner_dict
from legged_tendon.envs.registry import get_task
from legged_tendon.rl.runner import Runner, save_configs
from legged_tendon.rl.runs import find_checkpoint, find_run, new_run_dir


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def distributed_rank(args: argparse.Namespace) -> tuple[int, int, int]:
    """(global rank, local rank, world size) from torchrun's variables when --distributed is set."""
    if not getattr(args, "distributed", False):
        return 0, 0, 1
    import os

    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world < 2:
        raise SystemExit("--distributed: start with torchrun --nproc_per_node=N (WORLD_SIZE is not > 1)")
    return int(os.environ.get("RANK", "0")), int(os.environ.get("LOCAL_RANK", "0")), world


def build(args: argparse.Namespace, log_root: Path | None = None):
    """Resolve configs, build the env and the runner; returns (runner, env, run_dir, iterations).

    With ``args.distributed`` (under torchrun) each rank builds its own worlds on cuda:<LOCAL_RANK>
    (or the CPU with ``--device cpu``, gloo backend), seeds are offset by the rank, and only rank 0
    creates the run folder, logs and saves (``run_dir`` is None on the other ranks)."""
    rank, local_rank, world = distributed_rank(args)
    if world > 1 and args.device.startswith("cuda"):
        args.device = f"cuda:{local_rank}"
    task = get_task(args.task)
    env_over = dict(getattr(args, "env_overrides", {}) or {})
    if args.num_envs:
        env_over["env.num_envs"] = args.num_envs
    env_cfg = resolve(task.env_cfg, env_over)
    train_over = dict(getattr(args, "train_overrides", {}) or {})
    if args.seed is not None:
        train_over["seed"] = args.seed
    if args.max_iterations is not None:
        train_over["runner.max_iterations"] = args.max_iterations
    if args.run_name:
        train_over["runner.run_name"] = args.run_name
    if args.experiment_name:
        train_over["runner.experiment_name"] = args.experiment_name
    train_cfg = resolve(task.train_cfg, train_over)
    seed = int(train_cfg.seed) + rank
    seed_everything(seed)
    resume_ckpt = None
    if args.resume:
        resume_ckpt = find_checkpoint(find_run(train_cfg.runner.experiment_name, args.load_run, log_root),
                                      args.checkpoint)
    env = task.env_class(env_cfg, device=args.device, seed=seed)
    runner_cfg = runner_dict(train_cfg)
    runner_cfg["seed"] = seed
    run_dir = None
    if rank == 0:
        run_dir = new_run_dir(train_cfg.runner.experiment_name, train_cfg.runner.run_name, log_root)
        save_configs(run_dir, args.task, env_cfg, runner_cfg, {**vars(args), "world_size": world})
    runner = Runner(env, runner_cfg, str(run_dir) if run_dir else None, device=args.device)
    if resume_ckpt is not None:
        print(f"[train] resuming from {resume_ckpt}")
        runner.load(str(resume_ckpt))
    return runner, env, run_dir, int(train_cfg.runner.max_iterations)


def train(args: argparse.Namespace, log_root: Path | None = None) -> Path:
    """Train a task; returns the run folder."""
    t0 = time.time()
    runner, env, run_dir, iters = build(args, log_root)
    print(f"[train] task={args.task} envs={env.num_envs} device={args.device} iterations={iters} -> {run_dir}")
    runner.learn(iters, init_at_random_ep_len=True, max_time_s=getattr(args, "max_time_s", None))
    print(f"[train] done in {time.time() - t0:.1f} s; checkpoints in {run_dir}")
    if getattr(runner, "is_distributed", False):
        import torch.distributed as dist

        dist.barrier()
        dist.destroy_process_group()
    return run_dir
