"""Training curves from a run's tensorboard events -> PNG (reward, episode length, chosen terms).

    python -m legged_tendon.rl.curves logs/biped_jump/<run> [--out curve.png]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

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


def plot_curves(run_dir: Path, out: Path, tags: tuple[str, ...] = DEFAULT_TAGS, title: str = "") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = read_scalars(run_dir)
    found = [(t, resolve_tag(t, data)) for t in tags]
    found = [(t, name) for t, name in found if name is not None]
    if not found:
        raise ValueError(f"{run_dir}: none of the tags {', '.join(tags)} were logged")
    tags = tuple(t for t, _ in found)
    fig, axes = plt.subplots(1, len(tags), figsize=(4 * len(tags), 3.2))
    for ax, (tag, name) in zip(axes if len(tags) > 1 else [axes], found):
        x, y = data[name]
        ax.plot(x, y, lw=1.2)
        ax.set_title(tag, fontsize=9)
        ax.set_xlabel("PPO iteration")
        ax.grid(alpha=0.3)
    fig.suptitle(title or str(run_dir))
    fig.tight_layout()
    fig.savefig(out, dpi=80)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir")
    ap.add_argument("--out", default=None)
    ap.add_argument("--title", default="")
    a = ap.parse_args(argv)
    out = Path(a.out) if a.out else Path(a.run_dir) / "curves.png"
    try:
        print(plot_curves(Path(a.run_dir), out, title=a.title))
    except (FileNotFoundError, ValueError) as exc:
        print(f"curves: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
