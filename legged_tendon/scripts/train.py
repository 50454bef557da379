"""Train a policy:  python legged_tendon/scripts/train.py --task=biped_jump [--num_envs 4096] [--device cuda:0]

Time-boxed:  ... --max_time_s 600   (stops after the iteration passing 600 s, final checkpoint saved)
Multi-GPU:  torchrun --nproc_per_node=N legged_tendon/scripts/train.py --task=biped_jump --distributed
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("GIT_PYTHON_REFRESH", "quiet")  # rsl_rl imports GitPython at import time
os.environ.setdefault("MUJOCO_GL", "disable")
os.environ.setdefault("NCCL_NVLS_ENABLE", "0")  # never NVLink multicast (can take shared GPUs down)


def main(argv: list[str] | None = None) -> int:
    from legged_tendon.rl.train import train
    from legged_tendon.utils.cli import base_parser, check_args

    ap = base_parser(__doc__.strip())
    ap.add_argument("--distributed", action="store_true",
                    help="multi-GPU data-parallel training; start with torchrun --nproc_per_node=N")
    ap.add_argument("--max_time_s", type=float, default=None,
                    help="wall-clock budget of the learning loop, s: stop after the iteration that passes it and "
                         "save a final checkpoint (SIGTERM/Ctrl-C stop the same way)")
    args = check_args(ap, ap.parse_args(argv))
    if args.max_time_s is not None and args.max_time_s <= 0:
        ap.error(f"--max_time_s must be > 0 seconds, got {args.max_time_s}")
    from pathlib import Path

    train(args, Path(args.log_root) if args.log_root else None)
    return 0


if __name__ == "__main__":
    sys.exit(main())
