"""legged_tendon: RL for tendon-driven legged robots on NVIDIA Warp + Newton.

Subpackages:
    kernels   - the actuator chain (transmission, error model, torque bound) as Warp kernels,
                each with a NumPy reference.
    envs      - Newton environments (rsl-rl-lib 5.x VecEnv) and legged_gym-style configs.
    assets    - robot/actuator parameter files and the MJCF/USD generator.
    scripts   - thin command-line entry points (train, play, benchmarks).
"""

from pathlib import Path

__version__ = "0.1.0"

PACKAGE_ROOT = Path(__file__).resolve().parent
REPO_ROOT = PACKAGE_ROOT.parent
RESOURCES_DIR = REPO_ROOT / "resources"
ROBOTS_DIR = RESOURCES_DIR / "robots"
LOGS_DIR = REPO_ROOT / "logs"
