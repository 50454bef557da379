"""Train a policy:  python legged_tendon/scripts/train.py --task=biped_jump [--num_envs 4096] [--device cuda:0]

On an identified model:  ... --actuators <workbench output>/actuators_fitted.toml
Time-boxed:  ... --max_time_s 600   (stops after the iteration passing 600 s, final checkpoint saved)
Resume:  ... --resume [--load_run R] [--checkpoint I] --max_iterations N   (N MORE iterations, into a new run folder)
Multi-GPU:  torchrun --nproc_per_node=N legged_tendon/scripts/train.py --task=biped_jump --distributed
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("GIT_PYTHON_REFRESH", "quiet")  # rsl_rl imports GitPython at import time
os.environ.setdefault("MUJOCO_GL", "disable")
os.environ.setdefault("NCCL_NVLS_ENABLE", "0")  # never NVLink multicast (can take shared GPUs down)


def main(argv: list[str] | None = None) -> int:
    from legged_tendon.utils.warp_log import quiet_warp

    quiet_warp()  # Warp at warnings: no banner, no module-load lines
    from pathlib import Path

    from legged_tendon.envs.base.config import ConfigError, resolve
    from legged_tendon.envs.registry import get_task
    from legged_tendon.rl.runs import CheckpointError, clean_stray_tmp, find_checkpoint, find_run
    from legged_tendon.rl.train import train_task
    from legged_tendon.utils.cli import base_parser, check_args

    ap = base_parser(__doc__.strip(), prog="train.py")
    ap.add_argument("--distributed", action="store_true",
                    help="multi-GPU data-parallel training; start with torchrun --nproc_per_node=N")
    ap.add_argument("--max_time_s", type=float, default=None,
                    help="wall-clock budget of the learning loop, s: stop after the iteration that passes it and "
                         "save a final checkpoint (SIGTERM/Ctrl-C stop the same way)")
    argv = sys.argv[1:] if argv is None else list(argv)
    args = check_args(ap, ap.parse_args(argv))
    if args.max_time_s is not None and args.max_time_s <= 0:
        ap.error(f"--max_time_s must be > 0 seconds, got {args.max_time_s}")
    log_root = Path(args.log_root) if args.log_root else None
    resume_from = None
    if args.resume:
        experiment = args.experiment_name or resolve(get_task(args.task).train_cfg).runner.experiment_name
        try:
            run = find_run(experiment, args.load_run, log_root)
            clean_stray_tmp(run)
            resume_from = find_checkpoint(run, args.checkpoint)
        except (FileNotFoundError, CheckpointError) as exc:
            ap.error(f"--resume: {exc}")
    try:
        train_task(args.task, device=args.device, num_envs=args.num_envs, seed=args.seed,
                   iterations=args.max_iterations, env_overrides=args.env_overrides,
                   train_overrides=args.train_overrides, log_root=log_root, run_name=args.run_name,
                   experiment_name=args.experiment_name, resume_from=resume_from, max_time_s=args.max_time_s,
                   distributed=args.distributed, record={"argv": argv})
    except (ConfigError, CheckpointError) as exc:  # found while building (after the argument checks)
        ap.error(str(exc))
    return 0


if __name__ == "__main__":
    sys.exit(main())
