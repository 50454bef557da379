"""Report figures (matplotlib, Agg backend, small PNGs)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from legged_tendon.sysid.compare import CompareResult
    from legged_tendon.sysid.diagnose import Diagnosis
    from legged_tendon.sysid.replay import Prediction
    from legged_tendon.sysid.signatures import Evidence
    from legged_tendon.sysid.workflow import LadderStep

DPI = 80


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    path = Path(path)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    _plt().close(fig)
    return path


def timeseries(pred: Prediction, channel: str, joint: int, path: Path, t0: float = 0.0, span: float = 2.0,
               dt: float = 0.002, title: str = "", other: Prediction | None = None, other_label: str = "") -> Path:
    """Measured vs predicted (and residual) of one column over a time window."""
    plt = _plt()
    n0 = int(t0 / dt)
    n1 = min(pred.measured[channel].shape[0], n0 + int(span / dt))
    t = np.arange(n0, n1) * dt
    y = pred.measured[channel][n0:n1, joint]
    yh = pred.predicted[channel][n0:n1, joint]
    fig, ax = plt.subplots(2, 1, figsize=(8, 4.2), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    ax[0].plot(t, y, "k-", lw=0.8, label="measured")
    ax[0].plot(t, yh, "C1-", lw=0.9, label="model")
    ax[1].plot(t, y - yh, "C1-", lw=0.7, label="residual (model)")
    if other is not None:
        yo = other.predicted[channel][n0:n1, joint]
        ax[0].plot(t, yo, "C2--", lw=0.9, label=other_label)
        ax[1].plot(t, y - yo, "C2-", lw=0.7, label=f"residual ({other_label})")
    unit = pred.units.get(channel, "")
    ax[0].set_ylabel(f"{channel} ({unit})")
    ax[1].set_ylabel("residual")
    ax[1].set_xlabel("time (s)")
    ax[0].legend(fontsize=7, loc="upper right")
    ax[1].legend(fontsize=7, loc="upper right")
    ax[0].set_title(title or f"{channel}[{pred.joint_names[joint]}]", fontsize=9)
    return _save(fig, path)


def fit_bars(results: list[tuple[str, CompareResult]], channel: str, path: Path) -> Path:
    """Held-out fit % per joint of one channel for several models."""
    plt = _plt()
    names = list(results[0][1].prediction.joint_names)
    fig, ax = plt.subplots(figsize=(8, 3.0))
    w = 0.8 / len(results)
    for k, (label, res) in enumerate(results):
        vals = [res.fit(channel, j) for j in names]
        ax.bar(np.arange(len(names)) + k * w, np.clip(vals, -50, 100), width=w, label=label)
    ax.set_xticks(np.arange(len(names)) + 0.4 - w / 2)
    ax.set_xticklabels([n.replace("_pitch", "").replace("left_", "L ").replace("right_", "R ") for n in names],
                       fontsize=7, rotation=30)
    ax.set_ylabel(f"fit % ({channel}, held-out)")
    ax.set_ylim(min(0, ax.get_ylim()[0]), 102)
    ax.legend(fontsize=7)
    return _save(fig, path)


def ranking(diag: Diagnosis, path: Path, top: int = 10) -> Path:
    """Horizontal bars: residual reduction of the top candidates (significant in colour)."""
    plt = _plt()
    c = diag.candidates[:top][::-1]
    fig, ax = plt.subplots(figsize=(8, 0.3 * len(c) + 1.0))
    vals = [max(x.gain, x.stat, 1e-3) for x in c]
    cols = ["C0" if x.significant else "0.7" for x in c]
    ax.barh(range(len(c)), vals, color=cols)
    ax.set_xscale("log")
    ax.set_yticks(range(len(c)))
    ax.set_yticklabels([x.label for x in c], fontsize=7)
    ax.set_xlabel("residual reduction (noise variances; grey: not significant)")
    return _save(fig, path)


def evidence(ev: Evidence, path: Path, title: str = "") -> Path:
    """The signature plot of an Evidence (binned, binned2, ccf, plane, event or bars)."""
    plt = _plt()
    p = ev.plot
    kind = p.get("kind")
    fig, ax = plt.subplots(figsize=(5.2, 3.3))
    if kind == "binned":
        ax.errorbar(p["x"], p["y"], yerr=p["err"], fmt="o-", ms=3, lw=0.8)
        ax.axhline(0, color="0.6", lw=0.6)
        if p.get("xscale") == "symlog":
            ax.set_xscale("symlog", linthresh=0.01)
    elif kind == "binned2":
        for name, b in p["series"].items():
            ax.errorbar(b["x"], b["y"], yerr=b["err"], fmt="o-", ms=3, lw=0.8, label=name)
        ax.axhline(0, color="0.6", lw=0.6)
        ax.legend(fontsize=7)
    elif kind == "ccf":
        ax.plot(p["x"], p["y"], "o-", ms=3, lw=0.8)
        ax.axhspan(-p["band"], p["band"], color="0.85")
        ax.axvline(0, color="0.6", lw=0.6)
    elif kind == "plane":
        z = np.ma.masked_invalid(p["z"])
        lim = float(np.nanmax(np.abs(p["z"]))) if np.isfinite(p["z"]).any() else 1.0
        im = ax.pcolormesh(p["xedges"], p["yedges"], z, cmap="RdBu_r", vmin=-lim, vmax=lim)
        fig.colorbar(im, ax=ax, label=p.get("zlabel", ""))
    elif kind == "event":
        for name, y in p["series"].items():
            ax.plot(p["x"], y, lw=1.0, label=name)
        ax.axvline(0, color="0.6", lw=0.6)
        ax.legend(fontsize=7)
    elif kind == "bars":
        ax.bar(range(len(p["y"])), p["y"])
        ax.set_xticks(range(len(p["y"])))
        ax.set_xticklabels(p["labels"], fontsize=7)
        ax.axhline(0, color="0.6", lw=0.6)
    ax.set_xlabel(p.get("xlabel", ""), fontsize=8)
    ax.set_ylabel(p.get("ylabel", ""), fontsize=8)
    ax.set_title(title or ev.statistic, fontsize=9)
    return _save(fig, path)


def waterfall(ladder: list[LadderStep], path: Path) -> Path:
    """Error waterfall: held-out RMS (noise units) of the accepted steps, with the drop of each effect."""
    plt = _plt()
    steps = [s for s in ladder if s.accepted]
    vals = [s.held_rms for s in steps]
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for i, (s, v) in enumerate(zip(steps, vals)):
        if i == 0:
            ax.bar(i, v, color="0.5")
        else:
            ax.bar(i, vals[i - 1] - v, bottom=v, color="C2")
            ax.plot([i - 1.4, i + 0.4], [v, v], color="0.3", lw=0.6)
        ax.text(i, v, f"{v:.3g}", ha="center", va="bottom", fontsize=7)
    ax.bar(len(steps), vals[-1], color="C0")
    ax.text(len(steps), vals[-1], f"{vals[-1]:.3g}", ha="center", va="bottom", fontsize=7)
    ax.axhline(1.0, color="C3", ls="--", lw=0.8, label="noise floor (estimated)")
    labels = [s.label.replace("+ ", "+") for s in steps] + ["final"]
    ax.set_xticks(range(len(labels)))
    ax.set_xticklabels(labels, fontsize=7, rotation=15)
    # log scale: a first effect that removes most of the error does not hide the next ones
    lo = min(min(vals), 1.0)
    ax.set_yscale("log")
    ax.set_ylim(0.7 * lo, 1.5 * max(vals))
    ax.set_ylabel("held-out RMS residual (noise units, log scale)")
    ax.legend(fontsize=7)
    return _save(fig, path)


def evidence_curve(finding, path: Path) -> Path:
    """A residual-analysis finding: the residual's binned mean against the regressor it depends on."""
    plt = _plt()
    p = finding.plot
    fig, ax = plt.subplots(figsize=(5.2, 3.3))
    ax.plot(p["x"], p["y"], "o-", ms=3, lw=0.8)
    ax.axhline(0, color="0.6", lw=0.6)
    ax.set_xlabel(p.get("xlabel", finding.regressor) if finding.key not in ("motor_angle", "joint_angle_harmonic")
                  else f"phase of {finding.detail} in {finding.regressor} (rad)", fontsize=8)
    ax.set_ylabel(p.get("ylabel", "mean residual"), fontsize=8)
    ax.set_title(f"{finding.channel}[{finding.joint}]: {100 * finding.explained:.0f} % of the held-out residual",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
