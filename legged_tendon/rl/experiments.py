"""The paper's experiments in simulation, plus transfer to a plant with hidden effects.

``run_experiments(budget)`` trains biped_jump (coupling + error model + dynamic bound),
biped_jump_static (static peak clip) and biped_jump_direct (direct joint torques) with the same
budget and seeds, evaluates every policy on its training model and on the *plant* (the coupled
tendon chain with hidden effects the policies never saw), and writes a Markdown report with tables
(mean +- std over seeds) and figures in the style of the paper's Figures 5-14. With
``Budget.close_loop`` every biped_jump policy also goes through ``rl.closed_loop``: identify the plant
from its rollout with the workbench, retrain on the identified model, report the model-to-plant gap
before and after.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from legged_tendon.rl.closed_loop import LoopConfig, close_loop, report_section
from legged_tendon.rl.figures import compare_figure
from legged_tendon.rl.metrics import METRIC_LABELS
from legged_tendon.rl.play import eval_overrides, evaluate
from legged_tendon.rl.runs import find_checkpoint, write_json_atomic
from legged_tendon.rl.train import train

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

    def loop_config(self) -> LoopConfig:
        """The close-loop settings of this budget."""
        return LoopConfig(iterations=self.close_loop_iterations or self.iterations, num_envs=self.num_envs,
                          eval_envs=self.eval_envs, eval_seconds=self.eval_seconds, id_envs=self.close_loop_envs,
                          id_seconds=self.eval_seconds, device=self.device)


CLOSE_LOOP_TASK = "biped_jump"  # the paper's method; its training model is the plant's coupled chain


def _train(task: str, seed: int, b: Budget, log_root: Path) -> Path:
    args = argparse.Namespace(task=task, num_envs=b.num_envs, seed=seed, max_iterations=b.iterations,
                              device=b.device, headless=True, resume=False, load_run=None, checkpoint=None,
                              experiment_name=None, run_name=f"exp_s{seed}", distributed=False, log_root=None)
    return train(args, log_root)


def _mean_std(rows: list[dict], key: str) -> tuple[float, float]:
    v = np.array([r[key] for r in rows], dtype=float)
    return float(v.mean()), float(v.std())


def run_experiments(b: Budget, out: Path, progress=print) -> dict:
    """Train, evaluate on model and plant, write ``out``/results.json and figures; returns the results."""
    out.mkdir(parents=True, exist_ok=True)
    log_root = out / "logs"
    results: dict = {"budget": {**asdict(b), "seeds": list(b.seeds)}, "runs": {}}
    rollouts = {}
    t0 = time.time()
    for task in TASKS:
        for seed in b.seeds:
            progress(f"[experiments] train {task} seed {seed} ({b.iterations} it x {b.num_envs} envs)")
            run_dir = _train(task, seed, b, log_root)
            ckpt = find_checkpoint(run_dir)
            ev = eval_overrides(b.eval_envs, nominal=True)
            m_model, ro_model, _, _ = evaluate(task, run_dir, ckpt, ev, b.device, b.eval_seconds, seed)
            m_plant, ro_plant, _, _ = evaluate(task, run_dir, ckpt, {**ev, **b.plant}, b.device, b.eval_seconds, seed)
            results["runs"][f"{task}/{seed}"] = {"task": task, "seed": seed, "run_dir": str(run_dir),
                                                "model": m_model, "plant": m_plant}
            if b.close_loop and task == CLOSE_LOOP_TASK:
                progress(f"[experiments] close the loop: {task} seed {seed}")
                results.setdefault("close_loop", {})[f"{task}/{seed}"] = close_loop(
                    task, run_dir, ckpt, b.plant, b.loop_config(), out / "close_loop" / f"{task}_s{seed}", seed=seed,
                    original={"model": m_model, "plant": m_plant}, progress=progress)
            if seed == b.seeds[0]:
                rollouts[task] = (ro_model, ro_plant)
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


def write_report(results: dict, path: Path, command: str, hardware: str) -> Path:
    """docs/results.md-style Markdown: budget, tables (model, plant, drop), claims, figures."""
    s = summary(results)
    b = results["budget"]
    lines = ["# Paper experiments in simulation", "",
             f"Command: `{command}`  ", f"Hardware: {hardware}  ",
             f"Budget per policy: {b['iterations']} PPO iterations x {b['num_envs']} envs x 24 steps, seeds "
             f"{b['seeds']}; evaluation {b['eval_envs']} envs x {b['eval_seconds']} s, no noise, no pushes, "
             f"nominal model. Wall-clock {results['wall_clock_s'] / 60:.1f} min.", "",
             "Plant (hidden effects, same for every policy; the direct policy's joint commands go through the "
             "coupled chain as its deployment would): " + ", ".join(f"`{k}={v}`" for k, v in b["plant"].items()), ""]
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


def load_results(path: Path) -> dict:
    return json.loads(Path(path).read_text())
