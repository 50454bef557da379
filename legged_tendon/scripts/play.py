"""Play a trained policy:  python legged_tendon/scripts/play.py --task=biped_jump [--load_run R] [--checkpoint I]

Prints jump metrics, exports the policy (TorchScript + ONNX), the rollout as measurement logs, a plot,
a USD animation and, with --video, an MP4 (MuJoCo's offscreen renderer through EGL) into <run>/exported/.
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("GIT_PYTHON_REFRESH", "quiet")
# MuJoCo reads MUJOCO_GL once, when newton first imports it: an OpenGL context (EGL) only for --video
_VIDEO = "--video" in sys.argv[1:]
os.environ.setdefault("MUJOCO_GL", "egl" if _VIDEO else "disable")
if _VIDEO:
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])


def main(argv: list[str] | None = None) -> int:
    from legged_tendon.utils.warp_log import quiet_warp

    quiet_warp()  # Warp at warnings: no banner, no module-load lines
    from legged_tendon.rl.play import add_play_args, play
    from legged_tendon.utils.cli import base_parser, check_args

    ap = base_parser(__doc__.strip().splitlines()[0], prog="play.py")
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
