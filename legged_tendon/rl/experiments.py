"""The paper's experiments in simulation, plus transfer to a plant with hidden effects.

``run_experiments(budget)`` trains biped_jump (coupling + error model + dynamic bound),
biped_jump_static (static peak clip) and biped_jump_direct (direct joint torques) with the same
budget and seeds, evaluates every policy on its training model and on the *plant* (the coupled
tendon chain with hidden effects the policies never saw), and writes a Markdown report with tables
(mean +- std over seeds) and figures in the style of the paper's Figures 5-14. With
``Budget.close_loop`` every biped_jump policy also goes through ``rl.closed_loop``: identify the plant
from its rollout with the workbench, retrain on the identified model, report the model-to-plant gap
before and after.

``run_experiments(budget, out, jobs=N)`` with N > 1 runs the (task, seed) units as N concurrent
worker processes (``python -m legged_tendon.scripts.experiments --only TASK SEED ...``); each writes
its results entry and figure rollouts to ``out``/parts/ and the parent merges them into the same
results dict the sequential path builds (both go through ``run_unit`` and ``merge_units``).
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from legged_tendon.rl.figures import compare_figure
from legged_tendon.rl.metrics import METRIC_LABELS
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
                              max_time_s=b.max_time_s, set=[], env_overrides={}, train_overrides={})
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
    ev = eval_overrides(b.eval_envs, nominal=True)
    m_model, ro_model, _, _ = evaluate(task, run_dir, ckpt, ev, b.device, b.eval_seconds, seed)
    m_plant, ro_plant, _, _ = evaluate(task, run_dir, ckpt, {**ev, **b.plant}, b.device, b.eval_seconds, seed)
    entry = {"task": task, "seed": seed, "run_dir": str(run_dir), "model": m_model, "plant": m_plant,
             "iterations": iterations_run(ckpt), "train_s": train_s}
    loop = None
    if b.close_loop and task == CLOSE_LOOP_TASK:
        from legged_tendon.rl.closed_loop import close_loop

        progress(f"[experiments] close the loop: {task} seed {seed}")
        loop = close_loop(task, run_dir, ckpt, b.plant, b.loop_config(), out / "close_loop" / f"{task}_s{seed}",
                          seed=seed, original={"model": m_model, "plant": m_plant}, progress=progress)
    return UnitResult(task, seed, entry, loop, (ro_model, ro_plant) if seed == b.seeds[0] else None)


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


def part_path(out: Path, task: str, seed: int, suffix: str = ".pkl") -> Path:
    """<out>/parts/<task>_s<seed><suffix>: where a worker leaves its unit's result (and its output log)."""
    return out / "parts" / f"{task}_s{seed}{suffix}"


def write_part(path: Path, unit: UnitResult) -> Path:
    """Pickle a unit's result through a temp file + rename (the parent never reads half a file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        pickle.dump(unit, f)
    os.replace(tmp, path)
    return path


def read_part(path: Path) -> UnitResult:
    """A unit's result written by ``write_part``."""
    with open(path, "rb") as f:
        return pickle.load(f)


def run_worker(b: Budget, out: Path, task: str, seed: int, progress: Callable[[str], None] = print) -> Path:
    """Worker mode: run one unit and leave its result in <out>/parts/; returns the part's path."""
    return write_part(part_path(out, task, seed), run_unit(task, seed, b, out, progress))


def worker_argv(b: Budget, out: Path, task: str, seed: int) -> list[str]:
    """Command-line arguments of ``legged_tendon.scripts.experiments`` that run one unit as a worker."""
    return ["--only", task, str(seed), "--budget_json", b.to_json(), "--out", str(out)]  # workers share our cwd


_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def _echoed(line: str, in_traceback: bool) -> str | None:
    """A worker's output line as echoed by the parent (colour codes and padding removed), or None if not echoed:
    lines starting with "[", rsl_rl's "Learning iteration" lines, and everything from a traceback on."""
    s = _ANSI.sub("", line).rstrip()
    if in_traceback:
        return s
    s = s.strip()
    return s if s.startswith(("[", "Traceback")) or "Learning iteration" in s else None


class UnitFailed(RuntimeError):
    """A worker exited non-zero, or the run was interrupted by a signal."""


def run_parallel(b: Budget, out: Path, jobs: int, progress: Callable[[str], None] = print,
                 only: Sequence[tuple[str, int]] | None = None) -> list[UnitResult]:
    """Run every unit (or the (task, seed) units in ``only``) as one of at most ``jobs`` concurrent workers;
    returns their results in that order.

    Each worker's full output goes to <out>/parts/<task>_s<seed>.log; lines starting with "[", rsl_rl's
    "Learning iteration" lines and tracebacks are echoed with a "[task/seed]" prefix. If a worker fails, no
    further unit starts, the running ones finish (their checkpoints and parts stay on disk), then
    ``UnitFailed`` names the first failed unit. SIGTERM/SIGINT are forwarded to the running workers (their
    training stops after the current iteration with a checkpoint), no further unit starts, and
    ``UnitFailed`` is raised once they have exited."""
    chosen = list(units(b) if only is None else only)
    todo = list(chosen)
    total = len(todo)
    if not todo:
        return []
    progress(f"[experiments] {total} units on up to {jobs} worker processes")
    for task, seed in todo:
        part_path(out, task, seed).unlink(missing_ok=True)
    part_path(out, *todo[0]).parent.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    env.setdefault("OMP_NUM_THREADS", str(max(1, (os.cpu_count() or 1) // jobs)))
    lock = threading.Lock()
    running: dict[tuple[str, int], tuple[subprocess.Popen, threading.Thread]] = {}
    failed: list[tuple[str, int, int]] = []  # (task, seed, exit code)
    signalled: list[int] = []

    def pump(key: str, proc: subprocess.Popen, log: Path) -> None:
        tb = False
        with open(log, "w") as f:
            for line in proc.stdout:
                f.write(line)
                tb = tb or line.startswith("Traceback")
                if (shown := _echoed(line, tb)) is not None:
                    with lock:
                        progress(f"[{key}] {shown}")

    def forward(signum, _frame) -> None:
        signalled.append(signum)
        for proc, _ in list(running.values()):
            if proc.poll() is None:
                proc.send_signal(signum)

    main = threading.current_thread() is threading.main_thread()
    old = {s: signal.signal(s, forward) for s in (signal.SIGTERM, signal.SIGINT)} if main else {}
    try:
        while todo or running:
            while todo and len(running) < jobs and not failed and not signalled:
                task, seed = todo.pop(0)
                key = f"{task}/{seed}"
                proc = subprocess.Popen([sys.executable, "-m", "legged_tendon.scripts.experiments",
                                         *worker_argv(b, out, task, seed)], stdout=subprocess.PIPE,
                                        stderr=subprocess.STDOUT, text=True, bufsize=1, env=env)
                th = threading.Thread(target=pump, args=(key, proc, part_path(out, task, seed, ".log")), daemon=True)
                th.start()
                running[(task, seed)] = (proc, th)
            if (failed or signalled) and not running:
                break
            time.sleep(0.1)
            for (task, seed), (proc, th) in list(running.items()):
                if proc.poll() is not None:
                    th.join()
                    del running[(task, seed)]
                    if proc.returncode != 0:
                        failed.append((task, seed, proc.returncode))
                    with lock:
                        progress(f"[experiments] {task}/{seed} {'finished' if proc.returncode == 0 else 'FAILED'} "
                                 f"({total - len(todo) - len(running)}/{total} units done or failed)")
    finally:
        for proc, _ in running.values():  # only left here if the loop itself raised: stop the workers too
            proc.terminate()
            proc.wait()
        for s, h in old.items():
            signal.signal(s, h)
    if signalled:
        raise UnitFailed(f"experiments interrupted by {signal.Signals(signalled[0]).name}; checkpoints of the "
                         f"running units are under {out / 'logs'}")
    if failed:
        task, seed, rc = failed[0]
        raise UnitFailed(f"experiments: unit {task}/{seed} failed (exit code {rc}); its output: "
                         f"{part_path(out, task, seed, '.log')}")
    return [read_part(part_path(out, task, seed)) for task, seed in chosen]


def _mean_std(rows: list[dict], key: str) -> tuple[float, float]:
    v = np.array([r[key] for r in rows], dtype=float)
    return float(v.mean()), float(v.std())


def run_experiments(b: Budget, out: Path, progress=print, jobs: int = 1) -> dict:
    """Train, evaluate on model and plant, write ``out``/results.json and figures; returns the results.

    ``jobs`` > 1 runs that many units at once in worker processes (``run_parallel``); the results are the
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


def summary(results: dict) -> dict[str, dict[str, dict[str, tuple[float, float]]]]:
    """task -> {"model"|"plant"|"drop"} -> metric -> (mean, std over seeds)."""
    out: dict = {}
    for task in TASKS:
        rows = [r for r in results["runs"].values() if r["task"] == task]
        if not rows:
            continue
        out[task] = {}
        for where in ("model", "plant"):
            out[task][where] = {k: _mean_std([r[where] for r in rows], k) for k in REPORT_METRICS}
        drops = [{k: r["plant"][k] - r["model"][k] for k in REPORT_METRICS} for r in rows]
        out[task]["drop"] = {k: _mean_std(drops, k) for k in REPORT_METRICS}
    return out


def claims(s: dict) -> list[str]:
    """Plain statements of where the paper's two claims hold in these numbers and where they do not."""
    lines = []
    ours, static, direct = s.get("biped_jump"), s.get("biped_jump_static"), s.get("biped_jump_direct")
    if ours and static:
        o, st = ours["model"], static["model"]
        lines.append(f"Claim 2 (dynamic bound protects the actuators better than a static limit): over-bound share "
                     f"{o['over_bound_share'][0]:.3f} (ours) vs {st['over_bound_share'][0]:.3f} (static) — "
                     f"{'holds' if o['over_bound_share'][0] < st['over_bound_share'][0] else 'does NOT hold'}; "
                     f"peak joint power {o['peak_joint_power'][0]:.0f} W vs {st['peak_joint_power'][0]:.0f} W — "
                     f"{'lower' if o['peak_joint_power'][0] < st['peak_joint_power'][0] else 'NOT lower'}; "
                     f"apex gain {o['apex_gain'][0]:.3f} m vs {st['apex_gain'][0]:.3f} m — "
                     f"{'as high or higher' if o['apex_gain'][0] >= st['apex_gain'][0] else 'lower'}.")
    if ours and direct:
        o, d = ours["plant"], direct["plant"]
        lines.append(f"Claim 1 (coupling + error modelling gives smoother, more coordinated, higher jumps), judged on "
                     f"the coupled plant: apex gain {o['apex_gain'][0]:.3f} m (ours) vs {d['apex_gain'][0]:.3f} m "
                     f"(direct) — {'higher' if o['apex_gain'][0] > d['apex_gain'][0] else 'NOT higher'}; "
                     f"joint-velocity jitter {o['dof_vel_jitter'][0]:.3f} vs {d['dof_vel_jitter'][0]:.3f} rad/s — "
                     f"{'smoother' if o['dof_vel_jitter'][0] < d['dof_vel_jitter'][0] else 'NOT smoother'}; "
                     f"landing success {o['landing_success'][0]:.2f} vs {d['landing_success'][0]:.2f}.")
    return lines


def training_table(results: dict) -> list[str]:
    """Markdown lines: PPO iterations actually run and training wall clock (s) of every run ("-" if unknown)."""
    lines = ["## Training per run", "",
             ("PPO iterations that ran (a time budget can stop a training early) and each training's wall clock "
              "(environment build + learning loop; runs started with --jobs share the machine)."),
             "", "| task | seed | iterations | wall-clock s |", "| --- | --- | --- | --- |"]
    for r in results["runs"].values():
        it, ts = r.get("iterations"), r.get("train_s")
        lines.append(f"| {r['task']} | {r['seed']} | {'-' if it is None else it} | "
                     f"{'-' if ts is None else f'{ts:.1f}'} |")
    return lines + [""]


def write_report(results: dict, path: Path, command: str, hardware: str) -> Path:
    """docs/results.md-style Markdown: budget, tables (model, plant, drop), claims, figures."""
    from legged_tendon.rl.closed_loop import report_section

    s = summary(results)
    b = results["budget"]
    lines = ["# Paper experiments in simulation", "",
             f"Command: `{command}`  ", f"Hardware: {hardware}  ",
             f"Budget per policy: {b['iterations']} PPO iterations x {b['num_envs']} envs x 24 steps, seeds "
             f"{b['seeds']}; evaluation {b['eval_envs']} envs x {b['eval_seconds']} s, no noise, no pushes, "
             f"nominal model." + (f" Training time-boxed at {b['max_time_s']:g} s per run (wall clock of the "
                                  "learning loop)." if b.get("max_time_s") else "")
             + f" Wall-clock {results['wall_clock_s'] / 60:.1f} min.", "",
             "Plant (hidden effects, same for every policy; the direct policy's joint commands go through the "
             "coupled chain as its deployment would): " + ", ".join(f"`{k}={v}`" for k, v in b["plant"].items()), ""]
    lines += training_table(results)
    for where, title in (("model", "On the training model"), ("plant", "On the plant"),
                         ("drop", "Drop from model to plant (plant - model)")):
        lines += [f"## {title}", "", "| metric | unit | " + " | ".join(s) + " |",
                  "| --- | --- | " + " | ".join("---" for _ in s) + " |"]
        for k in REPORT_METRICS:
            label, unit = METRIC_LABELS[k]
            cells = [f"{s[t][where][k][0]:.4g} +- {s[t][where][k][1]:.2g}" for t in s]
            lines.append(f"| {label} | {unit} | " + " | ".join(cells) + " |")
        lines.append("")
    lines += ["## Where the paper's claims hold in simulation", ""] + [f"- {c}" for c in claims(s)] + [""]
    lines += report_section(results.get("close_loop", {}), REPORT_METRICS, METRIC_LABELS)
    lines += ["## Figures (env 0, first 4 s; blue solid = ours, orange dashed = baseline)", ""]
    for name, rel in results.get("figures", {}).items():
        lines.append(f"![{name}]({rel})")
    path.write_text("\n".join(lines) + "\n")
    return path


def main_args(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--iterations", type=int, default=300)
    ap.add_argument("--num_envs", type=int, default=4096)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--eval_envs", type=int, default=64)
    ap.add_argument("--eval_seconds", type=float, default=10.0)
    ap.add_argument("--device", default=None)
    ap.add_argument("--out", default="logs/experiments", help="folder for runs, results.json and figures")
    ap.add_argument("--report", default=None, help="Markdown report path (default: <out>/results.md)")
    ap.add_argument("--smoke", action="store_true", help="tiny CPU budget (CI)")
    ap.add_argument("--close_loop", action="store_true",
                    help="also identify the plant from each biped_jump rollout, retrain on it, report the gap")
    ap.add_argument("--close_loop_iterations", type=int, default=0,
                    help="PPO iterations of the warm-started retraining (default: --iterations)")
    ap.add_argument("--close_loop_envs", type=int, default=4, help="envs of the identification rollout")
    ap.add_argument("--jobs", type=int, default=1,
                    help="(task, seed) units run at once, each in its own process (default 1: one after another)")
    ap.add_argument("--max_time_s", type=float, default=None,
                    help="wall-clock budget of each training's learning loop, s: it stops after the iteration that "
                         "passes it and saves a checkpoint (the close-loop retraining is not time-boxed)")
    # worker mode of --jobs (one unit; the parent passes its budget as JSON)
    ap.add_argument("--only", nargs=2, metavar=("TASK", "SEED"), default=None, help=argparse.SUPPRESS)
    ap.add_argument("--budget_json", default=None, help=argparse.SUPPRESS)


def worker_from_args(args: argparse.Namespace) -> tuple[Budget, Path, str, int]:
    """(budget, out, task, seed) of a worker's arguments (``worker_argv``); ValueError names a bad one."""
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
    return json.loads(Path(path).read_text())
