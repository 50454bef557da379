"""Command-line arguments shared by train.py and play.py (legged_gym's flags).

Every user error is one line on stderr (``<prog>: error: ...``, naming the flag, key, file or value) and exit
status 2, before anything is built or any run folder is created: argparse's own errors included
(``OneLineParser``), and every ``--set`` value is type-checked and finite (``envs.base.config.resolve``) and
names a key, reward term or observation term the task has (``check_task_config``)."""

from __future__ import annotations

import argparse
import ast
import re
import warnings

import torch

from legged_tendon.envs.base.config import ConfigError, resolve
from legged_tendon.envs.base.observations import check_obs_names
from legged_tendon.envs.base.setup import RobotSetup
from legged_tendon.envs.registry import get_task, task_names
from legged_tendon.utils.parser import OneLineParser

CPU_DEFAULT_ENVS = 64


def base_parser(description: str, prog: str | None = None) -> argparse.ArgumentParser:
    ap = OneLineParser(prog=prog, description=description, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="biped_jump", help=f"registered task ({', '.join(task_names())})")
    ap.add_argument("--num_envs", type=int, default=None, help="number of parallel environments")
    ap.add_argument("--seed", type=int, default=None, help="random seed (default: the train config's)")
    ap.add_argument("--max_iterations", type=int, default=None,
                    help="PPO iterations (default: the train config's); with --resume: this many MORE iterations "
                         "after the checkpoint's (resuming model_99.pt with --max_iterations 50 runs 100..149)")
    ap.add_argument("--device", default=None, help="cuda:0 / cpu (default: CUDA if available)")
    ap.add_argument("--headless", action="store_true", help="no viewer (always true: Newton viewer not used)")
    ap.add_argument("--resume", action="store_true",
                    help="resume from a checkpoint (weights, optimizer, iteration counter) into a new run folder; "
                         "default: the newest intact model_<it>.pt of the newest run (a checkpoint that does not "
                         "load is skipped with a warning)")
    ap.add_argument("--load_run", default=None, help="run folder name to resume/play (default: newest)")
    ap.add_argument("--checkpoint", type=int, default=None, help="checkpoint iteration (default: latest)")
    ap.add_argument("--experiment_name", default=None, help="logs/<experiment_name>/ (default: the task's)")
    ap.add_argument("--run_name", default=None, help="suffix of the run folder")
    ap.add_argument("--log_root", default=None, help="folder holding logs/<experiment>/ (default: repo logs/)")
    ap.add_argument("--actuators", default=None, metavar="FILE",
                    help="actuator parameter file to simulate (default: the robot's actuators.toml); its [[effects]] "
                         "are simulated: a workbench-fitted file, or a plant such as plant_hidden_effects.toml")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="config override, repeatable: env.<section>.<key>=V or train.<section>.<key>=V "
                         "(V a Python literal, else a string), e.g. env.sim.use_cuda_graph=False")
    return ap


def parse_overrides(items: list[str]) -> tuple[dict, dict]:
    """``--set`` items -> (env overrides, train overrides) with dotted keys; ValueError names a bad item."""
    env, train = {}, {}
    for item in items:
        key, sep, raw = item.partition("=")
        target, dot, rest = key.strip().partition(".")
        if not sep or not dot or not rest or target not in ("env", "train"):
            raise ValueError(f"--set {item!r}: expected env.<key>=VALUE or train.<key>=VALUE")
        try:
            value = ast.literal_eval(raw.strip())
        except (ValueError, SyntaxError):
            value = raw.strip()
            if value.lower().lstrip("+-") in ("nan", "inf", "infinity"):
                value = float(value)  # a number, so the config check says "finite" (not "a string")
        (env if target == "env" else train)[rest] = value
    return env, train


def _strip_repeated_path(msg: str) -> str:
    """'actuator.file P: P: reason' -> 'P: reason' (the loader already names the file)."""
    parts = msg.split(": ")
    for i in range(len(parts) - 1):
        if parts[i].endswith(parts[i + 1]) or parts[i].split(" ")[-1] == parts[i + 1]:
            return ": ".join(parts[i + 1:])
    return msg


def check_task_config(task, env_cfg) -> None:
    """ConfigError for a reward or observation term name the task's env class does not provide (found here,
    from the class, instead of inside the env's constructor)."""
    known = sorted(task.env_class.reward_terms())
    for name in env_cfg.rewards.scales:
        if name not in known:
            raise ConfigError(f"rewards.scales.{name}: unknown reward term {name!r} (known: {', '.join(known)})")
    check_obs_names(task.env_class, env_cfg.observations)


def check_args(ap: argparse.ArgumentParser, args: argparse.Namespace) -> argparse.Namespace:
    """Validate arguments (exits with a one-line error) and pick the device."""
    if args.task not in task_names():
        ap.error(f"--task: unknown task {args.task!r} (registered: {', '.join(task_names())})")
    for name in ("num_envs", "max_iterations"):
        v = getattr(args, name)
        if v is not None and v < 1:
            ap.error(f"--{name} must be >= 1, got {v}")
    try:
        args.env_overrides, args.train_overrides = parse_overrides(getattr(args, "set", []) or [])
        task = get_task(args.task)
        env_cfg = resolve(task.env_cfg, args.env_overrides)  # unknown keys fail here, before anything is built
        check_task_config(task, env_cfg)
        resolve(task.train_cfg, args.train_overrides)
    except (ValueError, ConfigError) as exc:
        ap.error(f"--set: {exc}" if not str(exc).startswith("--set") else str(exc))
    if getattr(args, "actuators", None):
        args.env_overrides["actuator.file"] = args.actuators
        env_cfg = resolve(task.env_cfg, args.env_overrides)
    try:
        RobotSetup.from_cfg(env_cfg)  # a bad actuator file or effect fails here too
    except (ValueError, ConfigError) as exc:
        where = "--actuators" if getattr(args, "actuators", None) else "actuator file"
        ap.error(f"{where}: {_strip_repeated_path(str(exc))}")
    if args.device is None:
        args.device = "cuda:0" if torch.cuda.is_available() else "cpu"
        if args.device == "cpu":
            warnings.warn("no CUDA device: running on the CPU with few environments (slow; use a GPU for real training)",
                          stacklevel=2)
    elif args.device != "cpu" and not re.fullmatch(r"cuda(:\d+)?", args.device):
        ap.error(f"--device must be 'cpu' or 'cuda[:N]', got {args.device!r}")
    elif args.device.startswith("cuda") and not torch.cuda.is_available():
        ap.error(f"--device {args.device}: CUDA is not available on this machine")
    if args.device == "cpu" and args.num_envs is None:
        args.num_envs = CPU_DEFAULT_ENVS
    return args
