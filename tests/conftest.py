"""Shared fixtures: Warp on the CPU device, the tendon biped's actuator parameters, a seeded RNG.

Every kernel test runs on ``"cpu"`` (CI has no GPU). Expected values come either from the NumPy
references (``legged_tendon.kernels.*_ref``) or from formulas written out in the test itself.
"""

from __future__ import annotations

import os

os.environ.setdefault("GIT_PYTHON_REFRESH", "quiet")
os.environ.setdefault("MUJOCO_GL", "disable")

import numpy as np
import pytest
import warp as wp

from legged_tendon import ROBOTS_DIR
from legged_tendon.assets.actuator_params import ActuatorParams, load_actuator_params

ACTUATORS_TOML = ROBOTS_DIR / "tendon_biped" / "actuators.toml"
ROBOT_TOML = ROBOTS_DIR / "tendon_biped" / "robot.toml"
N_ENVS = 1024  # random batch size of the kernel-vs-reference tests (issue #2: >= 1000)
NUM_LEGS = 2
M = 5  # joints per leg
D = NUM_LEGS * M


@pytest.fixture(scope="session")
def device() -> str:
    """Warp initialised once per session; every test uses the CPU device."""
    wp.config.log_level = wp.LOG_WARNING  # no init banner or module-load lines
    wp.init()
    return "cpu"


@pytest.fixture(scope="session")
def params() -> ActuatorParams:
    """The committed actuator parameters of the tendon biped (never modified: the object is frozen)."""
    return load_actuator_params(ACTUATORS_TOML)


@pytest.fixture(autouse=True)
def _effect_library_restored():
    """Effects a test registers (a user effect file, an effect class written in the test) are removed after
    it, so no other test sees a larger library than the built-in one (a verdict test would then find them)."""
    import sys

    from legged_tendon.actuator.effects import plugins, registry

    names, files = set(registry._REGISTRY), set(plugins._LOADED)
    yield
    for name in set(registry._REGISTRY) - names:
        del registry._REGISTRY[name]
    for path in set(plugins._LOADED) - files:
        sys.modules.pop(plugins._LOADED.pop(path), None)


@pytest.fixture
def rng() -> np.random.Generator:
    """A fresh seeded generator per test, so every test is reproducible on its own."""
    return np.random.default_rng(20250715)


def to_wp(x: np.ndarray, device: str) -> wp.array:
    """float32 Warp copy of a NumPy array."""
    return wp.array(np.ascontiguousarray(x, dtype=np.float32), dtype=wp.float32, device=device)


def assert_close32(actual: np.ndarray, expected: np.ndarray, scale: float | np.ndarray | None = None,
                   rtol: float = 2e-5, name: str = "") -> None:
    """Compare a float32 kernel result with a float64 reference.

    The absolute tolerance is ``rtol`` times the magnitude of the terms that were summed (``scale``,
    default: max |expected|), which is what float32 rounding of a short dot product can reach.
    """
    expected = np.asarray(expected, dtype=np.float64)
    actual = np.asarray(actual, dtype=np.float64)
    assert actual.shape == expected.shape, f"{name}: shape {actual.shape} != {expected.shape}"
    if scale is None:
        scale = float(np.max(np.abs(expected))) if expected.size else 1.0
    atol = rtol * np.maximum(scale, 1e-6)
    np.testing.assert_allclose(actual, expected, rtol=rtol, atol=atol, err_msg=name)
