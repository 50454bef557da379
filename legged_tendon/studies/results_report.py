"""The Markdown report of the experiments (docs/results.md style) from ``studies.experiments`` results.

``write_report(results, path, command, hardware)`` writes the budget, the training table (iterations,
wall clock in s), the metric tables on model and plant and their drop (mean +- std over seeds), where the
paper's claims hold, the close-loop section and the figures.

Module dependencies (no import cycle): this module imports ``studies.experiments`` (constants) at import time
and ``studies.closed_loop`` inside ``write_report``; ``studies.experiments`` does not import this module.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from legged_tendon.rl.metrics import METRIC_LABELS
from legged_tendon.studies.budget import REPORT_METRICS, TASKS
from legged_tendon.studies.closed_loop import report_section
from legged_tendon.utils.parser import OneLineParser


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


ALPHA = 0.05  # two-sided significance level of the Welch test between two policies' seed means


def welch(a: tuple[float, float], b: tuple[float, float], n: int) -> tuple[float, float]:
    """(t, two-sided p) of Welch's unequal-variance t-test between two groups of ``n`` seeds given as
    (mean, population std). Identical constant groups give (0, 1); different constant groups (0, 0)."""
    from scipy import stats

    va, vb = (x[1] ** 2 * n / (n - 1) for x in (a, b))  # sample variances (ddof 1)
    d = a[0] - b[0]
    se2 = va / n + vb / n
    if se2 == 0:
        return (0.0, 1.0) if d == 0 else (float("inf") if d > 0 else float("-inf"), 0.0)
    t = d / np.sqrt(se2)
    dof = se2**2 / ((va / n) ** 2 / (n - 1) + (vb / n) ** 2 / (n - 1))
    return float(t), float(2.0 * stats.t.sf(abs(t), dof))


def compare(a: tuple[float, float], b: tuple[float, float], n_seeds: int, lower_is_better: bool) -> str:
    """Verdict of policy A's (mean, std over seeds) against B's on one metric: "better" / "worse" /
    "equal", then whether the difference is significant by Welch's t-test at ``ALPHA`` (p given); with one
    seed there is no spread to judge by and the text says so."""
    d = a[0] - b[0]
    word = "equal" if d == 0 else ("better" if (d < 0) == lower_is_better else "worse")
    if n_seeds < 2:
        return f"{word} (1 seed: no seed spread to judge the gap by)"
    _, p = welch(a, b, n_seeds)
    return f"{word} ({'significant' if p < ALPHA else 'not significant'}, Welch p = {p:.2g}, {n_seeds} seeds each)"


def _line(name: str, unit: str, fmt: str, a: tuple[float, float], b: tuple[float, float], labels: tuple[str, str],
          n: int, lower_is_better: bool) -> str:
    u = f" {unit}" if unit else ""
    return (f"{name} {a[0]:{fmt}} +- {a[1]:{fmt}}{u} ({labels[0]}) vs {b[0]:{fmt}} +- {b[1]:{fmt}}{u} "
            f"({labels[1]}): {labels[0]} {compare(a, b, n, lower_is_better)}")


def claims(s: dict, n_seeds: int = 1) -> list[str]:
    """Plain statements of where the paper's two claims hold in these numbers and where they do not, each
    metric with mean +- std over ``n_seeds`` seeds and whether the difference is significant (Welch's t-test)."""
    lines = []
    ours, static, direct = s.get("biped_jump"), s.get("biped_jump_static"), s.get("biped_jump_direct")
    if ours and static:
        o, st, lab = ours["model"], static["model"], ("ours", "static")
        lines.append("Claim 2 (the dynamic bound protects the actuators better than a static limit while jumping as "
                     "high or higher), on the training model: "
                     + "; ".join([_line("over-bound share", "", ".3g", o["over_bound_share"], st["over_bound_share"],
                                        lab, n_seeds, True),
                                  _line("peak joint power", "W", ".0f", o["peak_joint_power"], st["peak_joint_power"],
                                        lab, n_seeds, True),
                                  _line("apex gain", "m", ".3f", o["apex_gain"], st["apex_gain"], lab, n_seeds,
                                        False)]) + ".")
    if ours and direct:
        o, d, lab = ours["plant"], direct["plant"], ("ours", "direct")
        lines.append("Claim 1 (coupling + error modelling gives smoother, more coordinated, higher jumps), on the "
                     "coupled plant: "
                     + "; ".join([_line("apex gain", "m", ".3f", o["apex_gain"], d["apex_gain"], lab, n_seeds, False),
                                  _line("joint-velocity jitter", "rad/s", ".3f", o["dof_vel_jitter"],
                                        d["dof_vel_jitter"], lab, n_seeds, True),
                                  _line("roll RMS", "rad", ".3f", o["roll_rms"], d["roll_rms"], lab, n_seeds, True),
                                  _line("landing success", "", ".2f", o["landing_success"], d["landing_success"], lab,
                                        n_seeds, False)]) + ".")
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


def _code_line(p: dict) -> list[str]:
    commit = p.get("git_commit") or "not a git checkout"
    if p.get("git_dirty"):
        commit += " (with uncommitted changes)"
    pk = ", ".join(f"{k} {v}" for k, v in p.get("packages", {}).items())
    return [f"Code: {commit}; Python {p.get('python', '?')}; {pk}; run {p.get('date', '?')}  "]


def write_report(results: dict, path: Path, command: str, hardware: str, fig_root: Path | None = None) -> Path:
    """docs/results.md-style Markdown: budget, tables (model, plant, drop), claims, figures. The figure paths
    in ``results["figures"]`` are relative to ``fig_root`` (the experiments folder; default: the report's
    folder) and are written relative to the report's folder."""
    s = summary(results)
    b = results["budget"]
    lines = ["# Paper experiments in simulation", "",
             f"Command: `{command}`  ", f"Hardware: {hardware}  ",
             *(_code_line(results["provenance"]) if "provenance" in results else []),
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
    lines += (["## Where the paper's claims hold in simulation", ""]
              + [f"- {c}" for c in claims(s, len(b["seeds"]))] + [""])
    lines += report_section(results.get("close_loop", {}), REPORT_METRICS, METRIC_LABELS)
    lines += ["## Figures (env 0, first 4 s; blue solid = ours, orange dashed = baseline)", ""]
    root = Path(fig_root) if fig_root is not None else Path(path).parent
    for name, rel in results.get("figures", {}).items():
        lines.append(f"![{name}]({Path(os.path.relpath(root / rel, Path(path).parent)).as_posix()})")
    path.write_text("\n".join(lines) + "\n")
    return path


def main(argv: list[str] | None = None) -> int:
    """Re-render the Markdown report from an experiments folder's results.json (e.g. after editing it)."""
    import json
    import sys

    ap = OneLineParser(description=main.__doc__)
    ap.add_argument("results_json", help="<out>/results.json written by legged_tendon/scripts/experiments.py")
    ap.add_argument("--report", default=None, help="Markdown path (default: results.md beside results.json)")
    ap.add_argument("--command", default=None, help="the experiments command to print (default: results.json's provenance)")
    ap.add_argument("--hardware", default=None, help="the machine to print (default: results.json's provenance)")
    a = ap.parse_args(argv)
    src = Path(a.results_json)
    try:
        results = json.loads(src.read_text())
        for key in ("runs", "budget", "wall_clock_s"):
            if key not in results:
                raise ValueError(f"no {key!r} entry")
    except (OSError, ValueError) as exc:
        print(f"results_report: error: {src}: {exc}", file=sys.stderr)
        return 2
    prov = results.get("provenance", {})
    command = a.command or prov.get("command", "(not recorded)")
    hardware = a.hardware or prov.get("hardware", "(not recorded)")
    print(write_report(results, Path(a.report) if a.report else src.with_name("results.md"), command, hardware,
                       fig_root=src.parent))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
