"""Compare a model's prediction with the measurements: fit % per channel, joint, phase and split.

    fit % = 100 (1 - ||y - yhat|| / ||y - mean(y)||)

computed on the training and on the held-out split, for every phase present (stance, take-off,
flight, landing; "all" for logs without contacts) and over all phases together.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from legged_tendon.measurements import Log
from legged_tendon.sysid.metrics import fit_percent
from legged_tendon.sysid.replay import Backend, Prediction

SPLITS = ("train", "held")


@dataclass
class CompareResult:
    """Fit table of one prediction.

    Attributes:
        prediction: what was compared.
        rows: one dict per (channel, joint, split, phase) with fit %, RMS residual, samples; joint
            "all" = every column of the channel stacked, phase "all" = every sample of the split.
        checks: fit % of the extra comparisons (e.g. the recomputed clip bound vs the logged one).
    """

    prediction: Prediction
    rows: list[dict]
    checks: list[dict]

    def fit(self, channel: str, joint: str = "all", split: str = "held", phase: str = "all") -> float:
        """Fit % of one table cell; KeyError if it does not exist."""
        for r in self.rows:
            if (r["channel"], r["joint"], r["split"], r["phase"]) == (channel, joint, split, phase):
                return r["fit"]
        raise KeyError(f"no fit for channel={channel!r} joint={joint!r} split={split!r} phase={phase!r}")

    def channel_table(self) -> list[dict]:
        """Rows with joint "all" and phase "all": one per channel and split."""
        return [r for r in self.rows if r["joint"] == "all" and r["phase"] == "all"]

    def format_text(self, per_joint: bool = False) -> str:
        """A plain-text table for the terminal."""
        lines = [(f"{'channel':9s} {'joint':22s} {'phase':9s} {'fit% train':>10s} {'fit% held':>10s} "
                  f"{'rms held':>10s}")]
        keys = sorted({(r["channel"], r["joint"], r["phase"]) for r in self.rows},
                      key=lambda k: (k[0], k[1] != "all", k[1], k[2] != "all", k[2]))
        for ch, j, ph in keys:
            if (j != "all" and not per_joint) or (ph != "all" and j != "all"):
                continue
            tr = next((r for r in self.rows if (r["channel"], r["joint"], r["phase"], r["split"]) == (ch, j, ph, "train")), None)
            he = next((r for r in self.rows if (r["channel"], r["joint"], r["phase"], r["split"]) == (ch, j, ph, "held")), None)
            unit = self.prediction.units.get(ch, "")
            f = lambda r, k: f"{r[k]:10.1f}" if r and np.isfinite(r[k]) else f"{'-':>10s}"
            rms = f"{he['rms']:10.3g}" if he else f"{'-':>10s}"
            lines.append(f"{ch:9s} {j:22s} {ph:9s} {f(tr, 'fit')} {f(he, 'fit')} {rms} {unit}")
        for c in self.checks:
            fit = f"fit {c['fit']:.2f} %" if np.isfinite(c["fit"]) else "fit undefined (the logged values are constant)"
            lines.append(f"check {c['name']}: {fit}, max |diff| {c['max_abs_diff']:.3g} (recomputed from the logged "
                         "states vs logged)")
        return "\n".join(lines)


def compare_prediction(pred: Prediction) -> CompareResult:
    """Fit table of a Prediction."""
    rows = []
    phases = [p for p in dict.fromkeys(pred.phases.tolist())]
    names = list(pred.joint_names)
    for ch in pred.measured:
        y, yh = pred.measured[ch], pred.predicted[ch]
        live = ~pred.left_out.get(ch, np.zeros(y.shape[1], dtype=bool))  # "all": without dead or flipped sensors
        for split in SPLITS:
            m = pred.splits[split]
            for ph in ["all"] + [p for p in phases if p != "all"]:
                mm = m if ph == "all" else m & (pred.phases == ph)
                if mm.sum() < 2:
                    continue
                rows.append(_row(ch, "all", split, ph, y[mm][:, live], yh[mm][:, live]))
                for j, name in enumerate(names):
                    rows.append(_row(ch, name, split, ph, y[mm, j], yh[mm, j]))
    checks = []
    for name, (y, yh, m) in pred.checks.items():
        checks.append({"name": name, "fit": fit_percent(y[m], yh[m]),
                       "max_abs_diff": float(np.max(np.abs(y[m] - yh[m])))})
    return CompareResult(pred, rows, checks)


def _row(ch: str, joint: str, split: str, phase: str, y: np.ndarray, yh: np.ndarray) -> dict:
    return {"channel": ch, "joint": joint, "split": split, "phase": phase, "fit": fit_percent(y, yh),
            "rms": float(np.sqrt(np.mean((y - yh) ** 2))) if y.size else float("nan"), "n": int(y.shape[0])}


def compare(log: Log, backend: Backend) -> CompareResult:
    """Replay ``log`` through ``backend`` and tabulate the fit."""
    return compare_prediction(backend.predict(log))
