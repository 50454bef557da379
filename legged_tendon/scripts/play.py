"""Play a trained policy:  python legged_tendon/scripts/play.py --task=biped_jump [--load_run R] [--checkpoint I]

Prints jump metrics, exports the policy (TorchScript + ONNX), the rollout as measurement logs and a
USD animation into <run>/exported/.
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("GIT_PYTHON_REFRESH", "quiet")
os.environ.setdefault("MUJOCO_GL", "disable")


def main(argv: list[str] | None = None) -> int:
    from legged_tendon.rl.play import add_play_args, play
    from legged_tendon.utils.cli import base_parser, check_args

    ap = base_parser(__doc__.strip().splitlines()[0])
    add_play_args(ap)
    args = check_args(ap, ap.parse_args(argv))
    if args.seconds <= 0:
        ap.error(f"--seconds must be > 0, got {args.seconds}")
    from pathlib import Path

    from legged_tendon.envs.base.config import ConfigError
    from legged_tendon.rl.runs import CheckpointError

    try:
        play(args, Path(args.log_root) if args.log_root else None)
    except (FileNotFoundError, CheckpointError, ConfigError) as exc:
        print(f"play.py: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
