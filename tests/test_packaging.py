"""The package as a user installs it: a wheel built from the repo carries the robot files, and training
runs from another directory with the run folder under that directory's ./logs (or $LEGGED_TENDON_LOG_ROOT)."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from legged_tendon import REPO_ROOT

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run([sys.executable, "-m", "pip", "wheel", str(REPO_ROOT), "--no-deps", "--no-build-isolation",
                    "-q", "-w", str(out)], check=True, timeout=300)
    (whl,) = out.glob("legged_tendon-*.whl")
    return whl


def test_wheel_ships_the_robot_files(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for f in ("robot.toml", "actuators.toml", "plant_hidden_effects.toml", "tendon_biped.xml", "tendon_biped.usda"):
        assert f"legged_tendon/resources/robots/tendon_biped/{f}" in names, f
    assert not any(n.startswith(("tests/", "logs/", "docs/")) for n in names)


def test_installed_wheel_trains_from_another_directory(wheel, tmp_path):
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    work = tmp_path / "work"
    work.mkdir()
    env = {**os.environ, "PYTHONPATH": str(site), "GIT_PYTHON_REFRESH": "quiet", "MUJOCO_GL": "disable"}
    env.pop(LOG_ENV, None)
    code = ("import legged_tendon, sys; from legged_tendon import ROBOTS_DIR; "
            "assert legged_tendon.__file__.startswith(sys.argv[1]), legged_tendon.__file__; "
            "assert (ROBOTS_DIR / 'tendon_biped' / 'robot.toml').is_file(); "
            "from legged_tendon.scripts.train import main; "
            "sys.exit(main(['--device', 'cpu', '--num_envs', '2', '--max_iterations', '1', "
            "'--set', 'train.runner.num_steps_per_env=4']))")
    r = subprocess.run([sys.executable, "-c", code, str(site)], cwd=work, env=env, capture_output=True, text=True,
                       check=False, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    runs = list((work / "logs").glob("*/*/model_*.pt"))
    assert runs, f"no checkpoint under {work / 'logs'}: {r.stdout[-2000:]}"
    # the environment variable moves the log root
    root = tmp_path / "elsewhere"
    r = subprocess.run([sys.executable, "-c", code, str(site)], cwd=work, env={**env, LOG_ENV: str(root)},
                       capture_output=True, text=True, check=False, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    assert list(root.glob("*/*/model_*.pt"))


LOG_ENV = "LEGGED_TENDON_LOG_ROOT"
