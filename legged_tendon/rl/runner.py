"""OnPolicyRunner with atomic checkpoints (temp file + fsync + rename), a wall-clock budget and a clean stop on
SIGTERM/SIGINT (a final checkpoint is written), the env's counters in tensorboard, and the resolved configs saved."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import torch
from rsl_rl.runners import OnPolicyRunner

from legged_tendon.rl.runs import publish, tmp_path, write_json_atomic


def merge_log_extras(extras):
    """``extras`` with its ``"log"`` entries added to ``"episode"`` (a new dict; the env's dicts are not
    modified), or ``extras`` itself when it is not an env's extras dict with both."""
    if isinstance(extras, dict) and isinstance(extras.get("episode"), dict) and isinstance(extras.get("log"), dict):
        return {**extras, "episode": {**extras["episode"], **extras["log"]}}
    return extras


class _StopTraining(Exception):
    """Raised after an iteration's logging when the time budget is spent or a stop was requested."""


class Runner(OnPolicyRunner):
    """rsl-rl-lib's OnPolicyRunner; checkpoints can never be left half-written, multi-process training
    also runs on the CPU (gloo backend) besides rsl-rl-lib's NCCL/GPU path, and ``learn`` can stop
    early, after a whole iteration and with a final checkpoint, on a wall-clock budget or on
    SIGTERM/SIGINT (``timeout``, a cluster's pre-emption notice, Ctrl-C)."""

    stop_reason: str | None = None

    def __init__(self, env, train_cfg: dict, log_dir: str | None = None, device: str = "cpu") -> None:
        super().__init__(env, train_cfg, log_dir, device=device)
        # rsl-rl-lib logs only one of the env's two log dicts (extras["episode"], else extras["log"]); the env
        # keeps its counters (bad-state resets, non-finite actions) in "log", so the logger is handed both
        process = self.logger.process_env_step
        self.logger.process_env_step = lambda *a, **k: process(*(merge_log_extras(x) for x in a),
                                                               **{n: merge_log_extras(v) for n, v in k.items()})

    def learn(self, num_learning_iterations: int, init_at_random_ep_len: bool = False,
              max_time_s: float | None = None) -> None:
        """rsl-rl-lib's learning loop for ``num_learning_iterations`` iterations, or until ``max_time_s``
        seconds (wall clock, from this call) have passed or SIGTERM/SIGINT arrived; then the current
        iteration finishes, ``model_<it>.pt`` is saved and ``stop_reason`` says why it stopped."""
        if max_time_s is not None and max_time_s <= 0:
            raise ValueError(f"max_time_s must be > 0 seconds, got {max_time_s}")
        deadline = None if max_time_s is None else time.monotonic() + max_time_s
        self.stop_reason = None
        signalled: list[str] = []
        log = self.logger.log

        def log_then_check(*a, **k):
            log(*a, **k)
            reason = signalled[0] if signalled else ("time budget" if deadline and time.monotonic() >= deadline
                                                      else None)
            if self.is_distributed:  # every rank stops after the same iteration
                import torch.distributed as dist

                flag = torch.tensor([1.0 if reason else 0.0], device=self.device)
                dist.all_reduce(flag, op=dist.ReduceOp.MAX)
                reason = reason or ("another rank stopped" if flag.item() > 0 else None)
            if reason:
                self.stop_reason = reason
                raise _StopTraining

        def on_signal(signum, _frame):
            signalled.append(signal.Signals(signum).name)

        handlers = {}
        if threading.current_thread() is threading.main_thread():
            handlers = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
        self.logger.log = log_then_check
        try:
            super().learn(num_learning_iterations, init_at_random_ep_len=init_at_random_ep_len)
        except _StopTraining:
            it = self.current_learning_iteration
            print(f"[train] stopping after iteration {it}: {self.stop_reason}")
            if self.logger.writer is not None:
                self.save(os.path.join(self.logger.log_dir, f"model_{it}.pt"))
                self.logger.stop_logging_writer()
        finally:
            self.logger.log = log
            for s, h in handlers.items():
                signal.signal(s, h)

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
        """Write the checkpoint to ``<path>.<host>-<pid>.tmp``, flush it to disk, rename it to ``path``: a kill
        at any moment leaves either the previous state or the whole file (plus at most a stray temporary,
        which ``runs.clean_stray_tmp`` removes later)."""
        saved = self.alg.save()
        saved["iter"] = self.current_learning_iteration
        saved["infos"] = infos
        tmp = tmp_path(path)
        try:
            torch.save(saved, tmp)
            publish(tmp, Path(path))
        finally:
            tmp.unlink(missing_ok=True)
        self.logger.save_model(path, self.current_learning_iteration)


def save_configs(run_dir: Path, task: str, env_cfg, train_cfg: dict, args: dict) -> None:
    """Write env_cfg.json, train_cfg.json and the command-line arguments into the run folder."""
    write_json_atomic(run_dir / "env_cfg.json", env_cfg.to_dict())
    write_json_atomic(run_dir / "train_cfg.json", train_cfg)
    write_json_atomic(run_dir / "args.json", {"task": task, **args})
