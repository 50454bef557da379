"""Training curves from runs' tensorboard events -> PNG (reward, episode length, chosen terms); several
runs (seeds, tasks) are overlaid in the same panels: a colour per experiment folder, a line style per run.

    python -m legged_tendon.rl.curves logs/biped_jump/<run> [<run> ...] [--out curve.png]
"""

from __future__ import annotations

import sys
from pathlib import Path

from legged_tendon.utils.parser import OneLineParser

DEFAULT_TAGS = ("Training/mean_reward", "Training/mean_episode_length", "Episode/rew_height_tracking",
                "Episode/rew_jump_height", "Episode/rew_feet_swing", "Performance/steps_per_second")

# rsl-rl-lib renamed its tensorboard tags in 6.0; runs written by 5.x use the old names.
TAG_ALIASES: dict[str, tuple[str, ...]] = {
    "Training/mean_reward": ("Train/mean_reward",),
    "Training/mean_episode_length": ("Train/mean_episode_length",),
    "Performance/steps_per_second": ("Perf/total_fps",),
}


def resolve_tag(tag: str, logged: dict) -> str | None:
    """The name under which ``tag`` was logged (itself or an older rsl-rl-lib alias), or None."""
    for name in (tag, *TAG_ALIASES.get(tag, ())):
        if name in logged:
            return name
    return None


def read_scalars(run_dir: Path) -> dict[str, tuple[list[int], list[float]]]:
    """tag -> (iterations, values) from the tensorboard event files of ``run_dir``."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    files = sorted(Path(run_dir).glob("events.out.tfevents.*"))
    if not files:
        raise FileNotFoundError(f"{run_dir}: no tensorboard event files")
    out: dict[str, tuple[list[int], list[float]]] = {}
    for f in files:
        acc = EventAccumulator(str(f), size_guidance={"scalars": 0})
        acc.Reload()
        for tag in acc.Tags().get("scalars", []):
            steps, vals = out.setdefault(tag, ([], []))
            for ev in acc.Scalars(tag):
                steps.append(int(ev.step))
                vals.append(float(ev.value))
    return out


def _styles(runs: list[Path]) -> list[tuple[str, str, str]]:
    """(label, colour, line style) per run: runs of different experiments (parent folders, e.g. tasks) get
    different colours and ``experiment/run`` labels, the runs of one experiment different line styles."""
    groups = list(dict.fromkeys(r.parent.name for r in runs))
    seen: dict[str, int] = {}
    out = []
    for r in runs:
        g = r.parent.name
        k = seen[g] = seen.get(g, -1) + 1
        label = f"{g}/{r.name}" if len(groups) > 1 else r.name
        out.append((label, f"C{groups.index(g) % 10}", ("-", "--", ":", "-.")[k % 4]))
    return out


def plot_curves(run_dirs: Path | list[Path], out: Path, tags: tuple[str, ...] = DEFAULT_TAGS,
                title: str = "") -> Path:
    """One panel per tag found in any run (x: PPO iteration), one line per run; returns ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [Path(run_dirs)] if isinstance(run_dirs, (str, Path)) else [Path(r) for r in run_dirs]
    if not runs:
        raise ValueError("no run folders given")
    data = [read_scalars(r) for r in runs]
    shown = [t for t in tags if any(resolve_tag(t, d) for d in data)]
    if not shown:
        raise ValueError(f"{', '.join(map(str, runs))}: none of the tags {', '.join(tags)} were logged")
    styles = _styles(runs)
    fig, axes = plt.subplots(1, len(shown), figsize=(4 * len(shown), 3.2), squeeze=False)
    for ax, tag in zip(axes[0], shown):
        for run, d, (label, color, ls) in zip(runs, data, styles):
            name = resolve_tag(tag, d)
            if name is not None:
                ax.plot(*d[name], lw=1.2, color=color, ls=ls, label=label if len(runs) > 1 else None)
        ax.set_title(tag, fontsize=9)
        ax.set_xlabel("PPO iteration")
        ax.grid(alpha=0.3)
    if len(runs) > 1:
        axes[0][0].legend(fontsize=7)
    fig.suptitle(title or ", ".join(map(str, runs)))
    fig.tight_layout()
    fig.savefig(out, dpi=80)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = OneLineParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dirs", nargs="+", help="run folder(s) with tensorboard event files")
    ap.add_argument("--out", default=None, help="PNG path (default: <first run>/curves.png)")
    ap.add_argument("--title", default="")
    ap.add_argument("--tags", nargs="+", default=list(DEFAULT_TAGS),
                    help=f"scalar tags to plot, one panel each (default: {' '.join(DEFAULT_TAGS)})")
    a = ap.parse_args(argv)
    out = Path(a.out) if a.out else Path(a.run_dirs[0]) / "curves.png"
    try:
        print(plot_curves([Path(r) for r in a.run_dirs], out, tags=tuple(a.tags), title=a.title))
    except (FileNotFoundError, ValueError) as exc:
        print(f"curves: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
