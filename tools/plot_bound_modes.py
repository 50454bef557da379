"""Plot the knee's safe joint-torque interval [lo, hi] against the joint velocity in every bound mode.

    python tools/plot_bound_modes.py [--out docs/img/model/bound_modes.png]

Reads resources/robots/tendon_biped/actuators.toml and evaluates the NumPy reference
(``legged_tendon.kernels.torque_bound_ref.joint_torque_bound``) with no torque error (dtau = 0) and
eps = the file's; the figure is docs/model.md §4's.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from legged_tendon import ROBOTS_DIR
from legged_tendon.actuator.modes import BOUND_MODES
from legged_tendon.assets.actuator_params import load_actuator_params
from legged_tendon.kernels import torque_bound_ref as ref

KNEE = 3
OUT = Path(__file__).resolve().parents[1] / "docs" / "img" / "model" / "bound_modes.png"


def main(argv: list[str] | None = None) -> Path:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = load_actuator_params(ROBOTS_DIR / "tendon_biped" / "actuators.toml")
    k, P, pk, w = (float(x[KNEE]) for x in (p.k, p.power_limit, p.peak_torque, p.max_speed))
    qd = np.linspace(-30.0, 30.0, 1201)
    fig, axes = plt.subplots(2, 2, figsize=(9.0, 7.0), sharex=True, sharey=True)
    axes = axes.ravel()
    for ax, mode in zip(axes, BOUND_MODES):
        lo, hi = ref.joint_torque_bound(qd[:, None], np.zeros((qd.size, 1)), k, P, pk, w, p.epsilon, mode)
        lo, hi = lo[:, 0], hi[:, 0]
        ax.fill_between(qd, lo, hi, color="tab:blue", alpha=0.25, lw=0, label="allowed [lo, hi]")
        ax.plot(qd, hi, color="tab:blue", lw=1.5, label="hi")
        ax.plot(qd, lo, color="tab:red", lw=1.5, label="lo")
        if mode == "dc_motor":  # the motoring quadrant mirrored to both signs (before issue 13)
            old = k * pk * np.maximum(1.0 - k * np.abs(qd) / w, 0.0)
            ax.plot(qd, old, color="0.4", ls="--", lw=1.0, label="before: +-motoring line")
            ax.plot(qd, -old, color="0.4", ls="--", lw=1.0)
            for v in (5.0, 12.0):
                i = int(np.argmin(np.abs(qd - v)))
                ax.plot([v, v], [lo[i], hi[i]], color="k", lw=0.8, marker="_")
                ax.annotate(f"[{lo[i]:.0f}, {hi[i]:.0f}]", (v, hi[i]), textcoords="offset points", xytext=(4, 6),
                            fontsize=8)
        for v in (-w / k, w / k):
            ax.axvline(v, color="0.7", lw=0.8, ls=":")
        ax.axhline(0.0, color="0.5", lw=0.6)
        ax.set_title(mode)
        ax.grid(alpha=0.3)
    for ax in axes[2:]:
        ax.set_xlabel("knee joint velocity qd (rad/s)")
    for ax in axes[::2]:
        ax.set_ylabel("joint torque bound (N*m)")
    axes[2].legend(loc="lower left", fontsize=7)
    fig.suptitle(f"knee: k = {k:g}, tau_pk = {pk:g} N*m, P = {P:g} W, w_max = {w:g} rad/s, eps = {p.epsilon:g} rad/s, "
                 "dtau = 0\n(dotted: +-w_max/k, the no-load speed)", fontsize=9)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    plt.close(fig)
    print(args.out)
    return args.out


if __name__ == "__main__":
    main()
