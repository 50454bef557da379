"""Train a policy:  python legged_tendon/scripts/train.py --task=biped_jump [--num_envs 4096] [--device cuda:0]"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("GIT_PYTHON_REFRESH", "quiet")  # rsl_rl imports GitPython at import time
os.environ.setdefault("MUJOCO_GL", "disable")


def main(argv: list[str] | None = None) -> int:
    from legged_tendon.rl.train import train
    from legged_tendon.utils.cli import base_parser, check_args

    ap = base_parser(__doc__.strip())
    args = check_args(ap, ap.parse_args(argv))
    train(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
