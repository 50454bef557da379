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


def build(args: argparse.Namespace, log_root: Path | None = None):
    """Resolve configs, build the env and the runner; returns (runner, env, run_dir, iterations)."""
    task = get_task(args.task)
    env_over = {"env.num_envs": args.num_envs} if args.num_envs else {}
    env_cfg = resolve(task.env_cfg, env_over)
    train_over = {}
    if args.seed is not None:
        train_over["seed"] = args.seed
    if args.max_iterations is not None:
        train_over["runner.max_iterations"] = args.max_iterations
    if args.run_name:
        train_over["runner.run_name"] = args.run_name
    if args.experiment_name:
        train_over["runner.experiment_name"] = args.experiment_name
    train_cfg = resolve(task.train_cfg, train_over)
    seed_everything(int(train_cfg.seed))
    resume_ckpt = None
    if args.resume:
        resume_ckpt = find_checkpoint(find_run(train_cfg.runner.experiment_name, args.load_run, log_root),
                                      args.checkpoint)
    env = task.env_class(env_cfg, device=args.device, seed=int(train_cfg.seed))
    run_dir = new_run_dir(train_cfg.runner.experiment_name, train_cfg.runner.run_name, log_root)
    runner_cfg = runner_dict(train_cfg)
    save_configs(run_dir, args.task, env_cfg, runner_cfg, {k: v for k, v in vars(args).items()})
    runner = Runner(env, runner_cfg, str(run_dir), device=args.device)
    if resume_ckpt is not None:
        print(f"[train] resuming from {resume_ckpt}")
        runner.load(str(resume_ckpt))
    return runner, env, run_dir, int(train_cfg.runner.max_iterations)


def train(args: argparse.Namespace, log_root: Path | None = None) -> Path:
    """Train a task; returns the run folder."""
    t0 = time.time()
    runner, env, run_dir, iters = build(args, log_root)
    print(f"[train] task={args.task} envs={env.num_envs} device={args.device} iterations={iters} -> {run_dir}")
    runner.learn(iters, init_at_random_ep_len=True)
    print(f"[train] done in {time.time() - t0:.1f} s; checkpoints in {run_dir}")
    return run_dir
