"""Reproduce the paper's comparisons in simulation and test transfer to a plant with hidden effects.

``run_experiments(budget)`` trains biped_jump (coupling + error model + dynamic bound),
biped_jump_static (static peak clip) and biped_jump_direct (direct joint torques) with the same
budget and seeds, evaluates every policy on its training model and on the *plant* (the coupled
tendon chain with the hidden effects of ``resources/robots/tendon_biped/plant_hidden_effects.toml``, which
no policy saw), and writes results.json and figures in the style of the paper's Figures 5-14 (the
Markdown report with tables is ``studies.results_report.write_report``). With ``Budget.close_loop`` every
biped_jump policy also goes through ``studies.closed_loop``: identify the plant from its rollout with the
workbench, retrain on the identified actuator file, report the model-to-plant gap before and after.

``run_experiments(budget, out, jobs=N)`` with N > 1 runs the (task, seed) units as N concurrent worker
processes (``studies.jobs.run_parallel``); both paths go through ``studies.units.run_unit`` and
``studies.budget.merge_units``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from legged_tendon.rl.figures import compare_figure
from legged_tendon.rl.runs import write_json_atomic
from legged_tendon.studies.budget import LABELS, TASKS, Budget, merge_units, units
from legged_tendon.studies.jobs import finished_units, part_path, read_part, run_parallel, write_budget, write_part
from legged_tendon.studies.units import run_unit
from legged_tendon.utils.eta import Eta
from legged_tendon.utils.provenance import provenance


def run_experiments(b: Budget, out: Path, progress=print, jobs: int = 1, resume: bool = False) -> dict:
    """Train, evaluate on model and plant, write ``out``/results.json and figures; returns the results.

    ``jobs`` > 1 runs that many units at once in worker processes (``studies.jobs.run_parallel``); the results are the
    same dict as with ``jobs=1``. Every finished unit leaves its result in ``out``/parts/ at once; ``resume``
    reuses those of an earlier run with the same budget (ValueError if it differs) and runs only the units
    that have none. Needs all three TASKS (the figures compare them)."""
    if jobs < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    if len(set(b.seeds)) != len(b.seeds):
        raise ValueError(f"seeds must be distinct, got {list(b.seeds)}")
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    done = finished_units(b, out) if resume else []
    todo = [u for u in units(b) if u not in done]
    if done:
        progress(f"[experiments] resuming: {len(done)} of {len(done) + len(todo)} units already done "
                 f"(results in {out / 'parts'}), {len(todo)} to run")
    write_budget(out, b)
    if jobs == 1:
        eta = Eta(len(todo)) if todo else None
        for task, seed in todo:
            write_part(part_path(out, task, seed), run_unit(task, seed, b, out, progress))
            progress(f"[experiments] {task} seed {seed} finished: {eta.step()}")
    elif todo:
        run_parallel(b, out, jobs, progress, only=todo)
    parts = [read_part(part_path(out, task, seed)) for task, seed in units(b)]
    results, rollouts = merge_units(b, parts)
    results["wall_clock_s"] = time.time() - t0
    results["provenance"] = provenance(device=b.device)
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
    ap.add_argument("--out", default=None, help="folder for runs, results.json and figures (default: "
                    "<log root>/experiments, the log root as for train.py: $LEGGED_TENDON_LOG_ROOT, else the checkout's "
                    "logs/, else ./logs)")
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
    ap.add_argument("--resume", action="store_true",
                    help="reuse the results of the units an earlier run with the same budget finished in --out "
                         "(<out>/parts/) and run only the others")
    ap.add_argument("--jobs", type=int, default=1,
                    help="(task, seed) units run at once, each in its own process (default 1: one after another)")
    ap.add_argument("--max_time_s", type=float, default=None,
                    help="wall-clock budget of each training's learning loop, s: it stops after the iteration that "
                         "passes it and saves a checkpoint (the close-loop retraining is not time-boxed)")
    # worker mode of --jobs (one unit; the parent passes its budget as JSON)
    ap.add_argument("--only", nargs=2, metavar=("TASK", "SEED"), default=None, help=argparse.SUPPRESS)
    ap.add_argument("--budget_json", default=None, help=argparse.SUPPRESS)


def worker_from_args(args: argparse.Namespace) -> tuple[Budget, Path, str, int]:
    """(budget, out, task, seed) of a worker's arguments (``studies.jobs.worker_argv``); ValueError names a bad one."""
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
