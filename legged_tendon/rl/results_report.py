"""The Markdown report of the experiments (docs/results.md style) from ``rl.experiments`` results.

``write_report(results, path, command, hardware)`` writes the budget, the training table (iterations,
wall clock in s), the metric tables on model and plant and their drop (mean +- std over seeds), where the
paper's claims hold, the close-loop section and the figures.

Module dependencies (no import cycle): this module imports ``rl.experiments`` (constants) at import time
and ``rl.closed_loop`` inside ``write_report``; ``rl.experiments`` does not import this module.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from legged_tendon.rl.experiments import REPORT_METRICS, TASKS
from legged_tendon.rl.metrics import METRIC_LABELS


def _mean_std(rows: list[dict], key: str) -> tuple[float, float]:
    """(mean, population std) of ``key`` over ``rows``, in the metric's own unit."""
    v = np.array([r[key] for r in rows], dtype=float)
    return float(v.mean()), float(v.std())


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
