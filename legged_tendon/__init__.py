"""legged_tendon: RL for tendon-driven legged robots on NVIDIA Warp + Newton.

Subpackages:
    kernels   - the actuator chain (transmission, error model, torque bound) as Warp kernels,
                each with a NumPy reference.
    envs      - Newton environments (rsl-rl-lib 5.x VecEnv) and legged_gym-style configs.
    assets    - robot/actuator parameter files and the MJCF/USD generator.
    scripts   - thin command-line entry points (train, play, benchmarks).
"""

import os
from pathlib import Path

__version__ = "0.1.0"

PACKAGE_ROOT = Path(__file__).resolve().parent
REPO_ROOT = PACKAGE_ROOT.parent
RESOURCES_DIR = PACKAGE_ROOT / "resources"      # package data: shipped in the wheel (repo: resources/ links here)
ROBOTS_DIR = RESOURCES_DIR / "robots"
LOG_ROOT_ENV = "LEGGED_TENDON_LOG_ROOT"


def default_log_root() -> Path:
    """Where runs and experiment results go unless ``--log_root`` says otherwise: ``$LEGGED_TENDON_LOG_ROOT``
    if set, else ``logs/`` of the source checkout when running from one, else ``./logs``."""
    env = os.environ.get(LOG_ROOT_ENV)
    if env:
        return Path(env).expanduser()
    if (REPO_ROOT / "pyproject.toml").is_file() and (REPO_ROOT / "legged_tendon").is_dir():
        return REPO_ROOT / "logs"
    return Path.cwd() / "logs"


LOGS_DIR = default_log_root()
