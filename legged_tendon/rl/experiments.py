"""The paper's experiments in simulation, plus transfer to a plant with hidden effects.

``run_experiments(budget)`` trains biped_jump (coupling + error model + dynamic bound),
biped_jump_static (static peak clip) and biped_jump_direct (direct joint torques) with the same
budget and seeds, evaluates every policy on its training model and on the *plant* (the coupled
tendon chain with hidden effects the policies never saw), and writes results.json and figures in the
style of the paper's Figures 5-14 (the Markdown report with tables, mean +- std over seeds, is
``rl.results_report.write_report``). With ``Budget.close_loop`` every biped_jump policy also goes
through ``rl.closed_loop``: identify the plant from its rollout with the workbench, retrain on the
identified model, report the model-to-plant gap before and after.

``run_experiments(budget, out, jobs=N)`` with N > 1 runs the (task, seed) units as N concurrent
worker processes (``rl.jobs.run_parallel``); both paths go through ``run_unit`` and ``merge_units``.

Module dependencies (no import cycle): this module imports neither ``rl.jobs`` nor
``rl.results_report`` at import time; ``run_experiments`` imports ``rl.jobs.run_parallel`` inside the
function. ``rl.jobs`` and ``rl.results_report`` import this module (budget, units, constants).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from legged_tendon.rl.figures import compare_figure
from legged_tendon.rl.play import eval_overrides, evaluate
from legged_tendon.rl.runs import find_checkpoint, write_json_atomic
from legged_tendon.rl.train import train

if TYPE_CHECKING:  # rl.closed_loop pulls in the workbench and SciPy (seconds per worker): imported where used
    from legged_tendon.rl.closed_loop import LoopConfig

TASKS = ("biped_jump", "biped_jump_static", "biped_jump_direct")
LABELS = {"biped_jump": "ours (coupling + error model + dynamic bound)",
          "biped_jump_static": "static peak-torque limit", "biped_jump_direct": "direct joint torques"}

# The plant: what the real robot has and no policy saw in training (paper Sec. 4 names friction,
# backlash and unmodelled compliance as the model's gaps). All policies meet the same coupled chain.
PLANT = {"plant.enabled": True, "plant.deadband": 1.0, "plant.coulomb": 2.0, "plant.viscous": 0.3,
         "plant.extra_delay_steps": 1, "plant.stiffness_scale": 0.8,
         "actuator.model": "coupled", "actuator.elastic": "residual", "actuator.apply_motor_error": True}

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

    def loop_config(self) -> LoopConfig:
        """The close-loop settings of this budget."""
        from legged_tendon.rl.closed_loop import LoopConfig

        return LoopConfig(iterations=self.close_loop_iterations or self.iterations, num_envs=self.num_envs,
                          eval_envs=self.eval_envs, eval_seconds=self.eval_seconds, id_envs=self.close_loop_envs,
                          id_seconds=self.eval_seconds, device=self.device)


CLOSE_LOOP_TASK = "biped_jump"  # the paper's method; its training model is the plant's coupled chain


def _train(task: str, seed: int, b: Budget, log_root: Path) -> Path:
    # The run folder is log_root/<task's experiment_name>/<stamp>_exp_s<seed>: the experiment name differs per
    # task and the run name per seed, so concurrent units never share a folder even within the same second.
    args = argparse.Namespace(task=task, num_envs=b.num_envs, seed=seed, max_iterations=b.iterations,
                              device=b.device, headless=True, resume=False, load_run=None, checkpoint=None,
                              experiment_name=None, run_name=f"exp_s{seed}", distributed=False, log_root=None,
                              max_time_s=b.max_time_s, set=[], env_overrides=dict(b.env_overrides),
                              train_overrides={})
    return train(args, log_root)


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


def run_unit(task: str, seed: int, b: Budget, out: Path, progress: Callable[[str], None] = print) -> UnitResult:
    """Train one (task, seed), evaluate it on the model and on the plant, close the loop if the budget says so."""
    progress(f"[experiments] train {task} seed {seed} ({b.iterations} it x {b.num_envs} envs"
             + (f", at most {b.max_time_s:g} s" if b.max_time_s else "") + ")")
    t0 = time.time()
    run_dir = _train(task, seed, b, out / "logs")
    train_s = time.time() - t0
    ckpt = find_checkpoint(run_dir)
    ev = {**b.env_overrides, **eval_overrides(b.eval_envs, nominal=True)}
    m_model, ro_model, _, _ = evaluate(task, run_dir, ckpt, ev, b.device, b.eval_seconds, seed)
    m_plant, ro_plant, _, _ = evaluate(task, run_dir, ckpt, {**ev, **b.plant}, b.device, b.eval_seconds, seed)
    entry = {"task": task, "seed": seed, "run_dir": str(run_dir), "model": m_model, "plant": m_plant,
             "iterations": iterations_run(ckpt), "train_s": train_s}
    loop = None
    if b.close_loop and task == CLOSE_LOOP_TASK:
        progress(f"[experiments] close the loop: {task} seed {seed}")
        loop = close_loop(task, run_dir, ckpt, b.plant, b.loop_config(), out / "close_loop" / f"{task}_s{seed}",
                          seed=seed, original={"model": m_model, "plant": m_plant}, progress=progress)
    return UnitResult(task, seed, entry, loop, (ro_model, ro_plant) if seed == b.seeds[0] else None)


def close_loop(task: str, run_dir: Path, ckpt: Path, plant: Mapping[str, Any], cfg: LoopConfig, out: Path, *,
               seed: int = 1, original: Mapping[str, dict] | None = None,
               progress: Callable[[str], None] = print) -> dict:
    """``rl.closed_loop.close_loop``, imported on first call (it pulls in the workbench and SciPy: seconds per
    worker); a name of this module so that ``run_unit``'s loop can be stood in for in tests."""
    from legged_tendon.rl.closed_loop import close_loop as _close_loop

    return _close_loop(task, run_dir, ckpt, plant, cfg, out, seed=seed, original=original, progress=progress)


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


def run_experiments(b: Budget, out: Path, progress=print, jobs: int = 1) -> dict:
    """Train, evaluate on model and plant, write ``out``/results.json and figures; returns the results.

    ``jobs`` > 1 runs that many units at once in worker processes (``rl.jobs.run_parallel``); the results are the
    same dict as with ``jobs=1``. Needs all three TASKS (the figures compare them)."""
    if jobs < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    if len(set(b.seeds)) != len(b.seeds):
        raise ValueError(f"seeds must be distinct, got {list(b.seeds)}")
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    if jobs == 1:
        parts = [run_unit(task, seed, b, out, progress) for task, seed in units(b)]
    else:
        from legged_tendon.rl.jobs import run_parallel

        parts = run_parallel(b, out, jobs, progress)
    results, rollouts = merge_units(b, parts)
    results["wall_clock_s"] = time.time() - t0
    fig_dir = out / "img"
    figs = {}
    for base in ("biped_jump_direct", "biped_jump_static"):
        figs[base] = str(compare_figure(rollouts["biped_jump"][0], rollouts[base][0], LABELS["biped_jump"],
                                        LABELS[base], fig_dir / f"ours_vs_{base}.png",
                                        f"training model: ours vs {LABELS[base]}").relative_to(out))
    figs["plant"] = str(compare_figure(rollouts["biped_jump"][1], rollouts["biped_jump_direct"][1],
                                       LABELS["biped_jump"], LABELS["biped_jump_direct"], fig_dir / "plant_ours_vs_direct.png",
                                       "plant with hidden effects: ours vs direct").relative_to(out))
    results["figures"] = figs
    write_json_atomic(out / "results.json", results)
    return results


def main_args(ap: argparse.ArgumentParser) -> None:
    """Add the arguments of ``legged_tendon.scripts.experiments`` (and of its worker mode) to ``ap``."""
    ap.add_argument("--iterations", type=int, default=300, help="PPO iterations per training (default 300)")
    ap.add_argument("--num_envs", type=int, default=4096, help="parallel envs per training (default 4096)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3], help="training seeds, e.g. --seeds 1 2 3")
    ap.add_argument("--eval_envs", type=int, default=64, help="envs of each evaluation rollout")
    ap.add_argument("--eval_seconds", type=float, default=10.0, help="length of each evaluation rollout, s")
    ap.add_argument("--device", default=None, help="cuda:0 / cpu (default: CUDA if present)")
    ap.add_argument("--out", default="logs/experiments", help="folder for runs, results.json and figures")
    ap.add_argument("--report", default=None, help="Markdown report path (default: <out>/results.md)")
    ap.add_argument("--smoke", action="store_true", help="tiny CPU budget (CI)")
    ap.add_argument("--close_loop", action="store_true",
                    help="also identify the plant from each biped_jump rollout, retrain on it, report the gap")
    ap.add_argument("--close_loop_iterations", type=int, default=0,
                    help="PPO iterations of the warm-started retraining (default: --iterations)")
    ap.add_argument("--close_loop_envs", type=int, default=4, help="envs of the identification rollout")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="env config override of every training and evaluation (repeatable), e.g. "
                         "--set sim.compile_post_physics=True")
    ap.add_argument("--jobs", type=int, default=1,
                    help="(task, seed) units run at once, each in its own process (default 1: one after another)")
    ap.add_argument("--max_time_s", type=float, default=None,
                    help="wall-clock budget of each training's learning loop, s: it stops after the iteration that "
                         "passes it and saves a checkpoint (the close-loop retraining is not time-boxed)")
    # worker mode of --jobs (one unit; the parent passes its budget as JSON)
    ap.add_argument("--only", nargs=2, metavar=("TASK", "SEED"), default=None, help=argparse.SUPPRESS)
    ap.add_argument("--budget_json", default=None, help=argparse.SUPPRESS)


def worker_from_args(args: argparse.Namespace) -> tuple[Budget, Path, str, int]:
    """(budget, out, task, seed) of a worker's arguments (``rl.jobs.worker_argv``); ValueError names a bad one."""
    task, seed_text = args.only
    if task not in TASKS:
        raise ValueError(f"--only: unknown task {task!r} (expected one of {', '.join(TASKS)})")
    if args.budget_json is None:
        raise ValueError("--only needs --budget_json")
    try:
        seed = int(seed_text)
        b = Budget.from_json(args.budget_json)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"--only/--budget_json: {exc}") from None
    if seed not in b.seeds:
        raise ValueError(f"--only: seed {seed} is not among the budget's seeds {list(b.seeds)}")
    return b, Path(args.out), task, seed


def load_results(path: Path) -> dict:
    """The results dict that ``run_experiments`` wrote to ``path`` (results.json)."""
    return json.loads(Path(path).read_text())
