"""Plots in the style of the paper's Figures 5-14: one method against a baseline over one rollout.

Joint position, velocity and torque of hip pitch, knee and ankle (left leg), roll and pitch, base
(COM) and foot height against time. Inputs are ``Rollout`` objects; env 0 is plotted.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from legged_tendon.rl.metrics import _roll_pitch
from legged_tendon.rl.rollout import Rollout

JOINTS = {"hip pitch": 0, "knee": 3, "ankle": 4}


def _series(ro: Rollout, env: int = 0, seconds: float | None = 4.0) -> dict[str, np.ndarray]:
    n = ro.num_steps if seconds is None else min(ro.num_steps, int(round(seconds / ro.dt)))
    c = ro.channels
    roll, pitch = _roll_pitch(c["base_quat"][:n, env])
    safe = c["tau_j_safe"][:n, env]
    lo = c["tau_j_safe_lo"][:n, env] if "tau_j_safe_lo" in c else -safe
    resets = np.flatnonzero(np.asarray(ro.done[:n, env]))
    return {"t": np.arange(n) * ro.dt, "q": c["q"][:n, env], "qd": c["qd"][:n, env], "tau": c["tau_j"][:n, env],
            "safe": safe, "safe_lo": lo, "roll": roll, "pitch": pitch, "z": c["base_pos"][:n, env, 2],
            "foot": c["x_foot_z"][:n, env], "resets": (resets + 1) * ro.dt}


STYLES = (dict(color="tab:blue", ls="-"), dict(color="tab:orange", ls="--"), dict(color="tab:green", ls=":"))


def compare_figure(ours: Rollout, base: Rollout, label_ours: str, label_base: str, path: Path,
                   title: str, seconds: float = 4.0) -> Path:
    """Write a 3x4 panel PNG comparing two rollouts (blue solid = ours, orange dashed = baseline)."""
    return rollouts_figure([(ours, label_ours), (base, label_base)], path, title, seconds)


def rollouts_figure(items: list[tuple[Rollout, str]], path: Path, title: str, seconds: float | None = 4.0) -> Path:
    """Write a 3x4 panel PNG of up to three labelled rollouts (env 0, first ``seconds`` s; None: all of it):
    joint position (rad), velocity (rad/s) and torque (N*m, with the safe bound) of hip pitch, knee and ankle;
    roll, pitch (rad); base and highest-foot height (m). Episode resets are grey vertical lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not 1 <= len(items) <= len(STYLES):
        raise ValueError(f"rollouts_figure: 1 to {len(STYLES)} rollouts, got {len(items)}")
    styles = [(_series(ro, seconds=seconds), lab, st) for (ro, lab), st in zip(items, STYLES)]
    fig, ax = plt.subplots(3, 4, figsize=(16, 9), sharex=True)
    for col, (name, j) in enumerate(JOINTS.items()):
        for s, lab, st in styles:
            ax[0, col].plot(s["t"], s["q"][:, j], label=lab, **st)
            ax[1, col].plot(s["t"], s["qd"][:, j], **st)
            ax[2, col].plot(s["t"], s["tau"][:, j], **st)
            ax[2, col].plot(s["t"], s["safe"][:, j], color=st["color"], lw=0.6, alpha=0.5)
            ax[2, col].plot(s["t"], s["safe_lo"][:, j], color=st["color"], lw=0.6, alpha=0.5)
        ax[0, col].set_title(name)
        ax[0, col].set_ylabel("position (rad)")
        ax[1, col].set_ylabel("velocity (rad/s)")
        ax[2, col].set_ylabel("torque (N*m); thin: safe bound")
    for s, lab, st in styles:
        ax[0, 3].plot(s["t"], s["roll"], **st)
        ax[1, 3].plot(s["t"], s["pitch"], **st)
        ax[2, 3].plot(s["t"], s["z"], **st)
        ax[2, 3].plot(s["t"], s["foot"].max(axis=1), color=st["color"], lw=0.8, alpha=0.6)
    ax[0, 3].set_title("posture / height")
    ax[0, 3].set_ylabel("roll (rad)")
    ax[1, 3].set_ylabel("pitch (rad)")
    ax[2, 3].set_ylabel("base (thick) / foot (thin) height (m)")
    for x in ax[2]:
        x.set_xlabel("time (s)")
    resets = np.unique(np.concatenate([s["resets"] for s, _, _ in styles]))
    for x in ax.flat:
        for t in resets:
            x.axvline(t, color="0.6", lw=0.8, ls="-.", zorder=0)
    if len(resets):
        ax[0, 0].plot([], [], color="0.6", lw=0.8, ls="-.", label="episode reset")
    ax[0, 0].legend(loc="best")
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path
