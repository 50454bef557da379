"""Task registry: name -> (env class, env config class, train config class)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from legged_tendon.envs.base.config import Cfg, ConfigError, resolve
from legged_tendon.envs.biped_jump import config as biped_cfg
from legged_tendon.envs.biped_jump.biped_jump import BipedJump


@dataclass(frozen=True)
class Task:
    name: str
    env_class: type
    env_cfg: type
    train_cfg: type


_TASKS: dict[str, Task] = {}


def register_task(name: str, env_class: type, env_cfg: type, train_cfg: type) -> None:
    """Register a task; the name must be new."""
    if name in _TASKS:
        raise ValueError(f"task {name!r} is already registered")
    _TASKS[name] = Task(name, env_class, env_cfg, train_cfg)


def task_names() -> list[str]:
    return sorted(_TASKS)


def get_task(name: str) -> Task:
    """Look up a registered task (one-line error listing the known names)."""
    if name not in _TASKS:
        raise ConfigError(f"unknown task {name!r} (registered: {', '.join(sorted(_TASKS))})")
    return _TASKS[name]


def make_env(name: str, overrides: Mapping[str, Any] | None = None, device: str = "cpu", seed: int = 0):
    """Build the task's environment with dotted-key config overrides; returns (env, env_cfg)."""
    task = get_task(name)
    cfg = resolve(task.env_cfg, overrides)
    return task.env_class(cfg, device=device, seed=seed), cfg


def make_train_cfg(name: str, overrides: Mapping[str, Any] | None = None) -> Cfg:
    """Resolved training config of a task."""
    return resolve(get_task(name).train_cfg, overrides)


register_task("biped_jump", BipedJump, biped_cfg.BipedJumpCfg, biped_cfg.BipedJumpCfgPPO)
register_task("biped_jump_static", BipedJump, biped_cfg.BipedJumpStaticCfg, biped_cfg.BipedJumpStaticCfgPPO)
register_task("biped_jump_direct", BipedJump, biped_cfg.BipedJumpDirectCfg, biped_cfg.BipedJumpDirectCfgPPO)
