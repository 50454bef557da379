"""What the paper's experiments are made of: the tasks, the plant, the budget and one (task, seed) unit's result.

Plain data (no simulator, no workbench imported): the experiments (``studies.experiments``), their worker
processes (``studies.jobs``) and the report (``studies.results_report``) all import it.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path

TASKS = ("biped_jump", "biped_jump_static", "biped_jump_direct")
LABELS = {"biped_jump": "ours (coupling + error model + dynamic bound)",
          "biped_jump_static": "static peak-torque limit", "biped_jump_direct": "direct joint torques"}

# The plant: what the real robot has and no policy saw in training (paper Sec. 4 names friction,
# backlash and unmodelled compliance as the model's gaps): an actuator file with hidden effects (driver
# dead band, joint friction, softer tendons, 20 ms command latency). All policies meet the same coupled chain.
PLANT_FILE = "plant_hidden_effects.toml"
PLANT = {"actuator.file": PLANT_FILE, "actuator.model": "coupled", "actuator.elastic": "residual",
         "actuator.apply_motor_error": True}

REPORT_METRICS = ("apex_gain", "flight_time", "foot_clearance", "landing_success", "over_bound_share",
                  "peak_joint_power", "roll_rms", "pitch_rms", "dof_vel_jitter", "torque_overshoot", "falls")


@dataclass
class Budget:
    """Training and evaluation budget (the same for every task and seed)."""

    iterations: int = 300
    num_envs: int = 4096
    seeds: tuple[int, ...] = (1, 2, 3)
    eval_envs: int = 64
    eval_seconds: float = 10.0
    device: str = "cuda:0"
    plant: dict = field(default_factory=lambda: dict(PLANT))
    close_loop: bool = False         # identify the plant, retrain, gap before/after (biped_jump only)
    close_loop_iterations: int = 0   # PPO iterations of the warm-started retraining; 0 = ``iterations``
    close_loop_envs: int = 4         # envs of the identification rollout (eval_seconds each)
    max_time_s: float | None = None  # wall-clock budget of each training's learning loop, s (None: no limit)
    env_overrides: dict = field(default_factory=dict)  # env config overrides of every training and evaluation

    def to_json(self) -> str:
        """The budget as one JSON string (``from_json`` gives it back; plant values are JSON scalars)."""
        return json.dumps({**asdict(self), "seeds": list(self.seeds)}, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> Budget:
        """The budget written by ``to_json``."""
        d = json.loads(text)
        if not isinstance(d, dict):
            raise TypeError(f"a budget is a JSON object, got {type(d).__name__}")
        return cls(**{**d, **({"seeds": tuple(d["seeds"])} if "seeds" in d else {})})


CLOSE_LOOP_TASK = "biped_jump"  # the paper's method; its training model is the plant's coupled chain


def iterations_run(ckpt: Path) -> int:
    """PPO iterations a fresh (not resumed) training made: its final checkpoint is model_<last>.pt, 0-based."""
    stem = ckpt.stem
    if not stem.startswith("model_") or not stem[6:].isdigit():
        raise ValueError(f"{ckpt}: not a model_<iteration>.pt checkpoint")
    return int(stem[6:]) + 1


@dataclass
class UnitResult:
    """What one (task, seed) unit contributes to the results: its runs entry, its close-loop entry (or None)
    and, for the first seed, the (model, plant) rollouts the figures need (else None)."""

    task: str
    seed: int
    entry: dict
    close_loop: dict | None = None
    rollouts: tuple | None = None

    @property
    def key(self) -> str:
        return f"{self.task}/{self.seed}"


def units(b: Budget) -> list[tuple[str, int]]:
    """Every (task, seed) of the budget, in the order the sequential path runs them."""
    return [(task, seed) for task in TASKS for seed in b.seeds]


def merge_units(b: Budget, parts: Iterable[UnitResult]) -> tuple[dict, dict]:
    """(results without wall clock and figures, task -> (model, plant) rollouts) from the units' results;
    every unit of the budget must be there exactly once."""
    by_key = {}
    for u in parts:
        if u.key in by_key:
            raise ValueError(f"unit {u.key} given twice")
        by_key[u.key] = u
    want = [f"{t}/{s}" for t, s in units(b)]
    if missing := [k for k in want if k not in by_key]:
        raise ValueError(f"no results for unit(s) {', '.join(missing)}")
    if extra := sorted(set(by_key) - set(want)):
        raise ValueError(f"unit(s) {', '.join(extra)} are not in the budget")
    results: dict = {"budget": {**asdict(b), "seeds": list(b.seeds)}, "runs": {}}
    rollouts = {}
    for k in want:
        u = by_key[k]
        results["runs"][k] = u.entry
        if u.close_loop is not None:
            results.setdefault("close_loop", {})[k] = u.close_loop
        if u.rollouts is not None:
            rollouts[u.task] = u.rollouts
    return results, rollouts


