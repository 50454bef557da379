"""OnPolicyRunner with atomic checkpoints (temp file + rename) and the resolved configs saved."""

from __future__ import annotations

import os
from pathlib import Path

import torch
from rsl_rl.runners import OnPolicyRunner

from legged_tendon.rl.runs import write_json_atomic


class Runner(OnPolicyRunner):
    """rsl-rl-lib's OnPolicyRunner; checkpoints can never be left half-written, and multi-process
    training also runs on the CPU (gloo backend) besides rsl-rl-lib's NCCL/GPU path."""

    def _configure_multi_gpu(self) -> None:
        world = int(os.getenv("WORLD_SIZE", "1"))
        if world <= 1 or self.device != "cpu":
            super()._configure_multi_gpu()
            return
        import torch.distributed as dist

        self.gpu_world_size = world
        self.is_distributed = True
        self.gpu_local_rank = int(os.getenv("LOCAL_RANK", "0"))
        self.gpu_global_rank = int(os.getenv("RANK", "0"))
        self.cfg["multi_gpu"] = {"global_rank": self.gpu_global_rank, "local_rank": self.gpu_local_rank,
                                 "world_size": world}
        if not dist.is_initialized():
            dist.init_process_group(backend="gloo", rank=self.gpu_global_rank, world_size=world)

    def save(self, path: str, infos: dict | None = None) -> None:
        saved = self.alg.save()
        saved["iter"] = self.current_learning_iteration
        saved["infos"] = infos
        tmp = f"{path}.tmp"
        torch.save(saved, tmp)
        os.replace(tmp, path)
        self.logger.save_model(path, self.current_learning_iteration)


def save_configs(run_dir: Path, task: str, env_cfg, train_cfg: dict, args: dict) -> None:
    """Write env_cfg.json, train_cfg.json and the command-line arguments into the run folder."""
    write_json_atomic(run_dir / "env_cfg.json", env_cfg.to_dict())
    write_json_atomic(run_dir / "train_cfg.json", train_cfg)
    write_json_atomic(run_dir / "args.json", {"task": task, **args})
