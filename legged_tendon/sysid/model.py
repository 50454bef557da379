"""The actuator model of one log: prediction, noise scales and weighted residuals.

The fit criterion of the workbench is the sum of squared residuals of every usable output column
(channel x joint), each divided by its noise scale sigma, so that N*m and rad columns are comparable
and a perfect model leaves residuals of unit variance. sigma is estimated from the residual of the
model itself with a robust third-difference estimator (MAD of r[t] - 3r[t-1] + 3r[t-2] - r[t-3],
divided by sqrt(20)): smooth model errors (a delay, a saturation) barely enter it, sparse jumps
(friction at a reversal) do not move a median.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from legged_tendon.actuator.effects.base import STAGES, EffectInstance
from legged_tendon.actuator.numpy_chain import Signals, first_stage, run_chain
from legged_tendon.sysid.data import ReplayData
from legged_tendon.sysid.metrics import MAD_TO_SIGMA, robust_sigma  # noqa: F401  (re-used names)

Column = tuple[str, int]


@dataclass
class Model:
    """A set of effect instances on top of the nominal chain, evaluated on one prepared log.

    ``predict`` caches the signals at the entry of every stage so that a candidate effect can be
    evaluated from its own stage onwards (``predict_with``).
    """

    data: ReplayData
    instances: tuple[EffectInstance, ...] = ()

    def __post_init__(self) -> None:
        self.instances = tuple(self.instances)
        self._sig, self._snaps = run_chain(self.data.inputs, self.instances, record=True)

    @property
    def signals(self) -> Signals:
        return self._sig

    def outputs(self) -> dict[str, np.ndarray]:
        """Predicted outputs (T, D) of the channels the log measures."""
        out = self._sig.outputs()
        return {c: out[c][0] for c in self.data.measured}

    def residual(self) -> dict[str, np.ndarray]:
        """Measured minus predicted, (T, D) per channel (all samples; use the data's masks)."""
        pred = self.outputs()
        return {c: self.data.measured[c] - pred[c] for c in self.data.measured}

    def with_instances(self, instances: Sequence[EffectInstance]) -> Model:
        return Model(self.data, tuple(instances))

    def predict_with(self, extra: Sequence[EffectInstance], thetas: Sequence[np.ndarray], C: int
                     ) -> dict[str, np.ndarray]:
        """Outputs (C, T, D) of this model plus ``extra`` instances with (C_i, p_i) parameter rows.

        The base instances keep their parameters; evaluation resumes at the earliest stage of the
        extra instances from the cached signals (base instances at earlier stages are unchanged).
        """
        extra = list(extra)
        stage = first_stage(extra) if extra else STAGES[-1]
        insts = list(self.instances) + extra
        base_th = [inst.theta[None, :] for inst in self.instances]
        sig, _ = run_chain(self.data.inputs, insts, base_th + list(thetas), C=C, resume=(stage, self._snaps))
        out = sig.outputs()
        return {c: out[c] for c in self.data.measured}

    def predict_all(self, instances: Sequence[EffectInstance], thetas: Sequence[np.ndarray], C: int
                    ) -> dict[str, np.ndarray]:
        """Outputs (C, T, D) of the nominal chain plus ``instances`` (this model's instances ignored)."""
        sig, _ = run_chain(self.data.inputs, list(instances), list(thetas), C=C)
        out = sig.outputs()
        return {c: out[c] for c in self.data.measured}


def estimate_sigma(data: ReplayData, residual: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Noise scale per channel and column from a model residual on the valid samples (inf: unusable).

    A column is unusable when it carries neither signal nor noise (e.g. an encoder error that is
    exactly zero in a simulated log) or when the log's checks left it out (``data.left_out``: a dead sensor, a flipped sign).
    """
    out = {}
    for c, r in residual.items():
        rv = r[data.valid]
        s = robust_sigma(rv)
        y = data.measured[c][data.valid]
        scale = np.maximum(np.abs(y).max(axis=0), 1e-300)
        out_ = data.left_out.get(c, np.zeros(s.shape, dtype=bool))
        out[c] = np.where((s > 1e-9 * scale) & ~out_, s, np.inf)
    return out


def usable_columns(data: ReplayData) -> list[Column]:
    """(channel, column) pairs with a finite noise scale."""
    return [(c, j) for c in data.measured for j in range(data.inputs.D) if np.isfinite(data.sigma[c][j])]


class Objective:
    """Weighted residuals of a set of columns on a sample mask.

    Attributes:
        cols: the (channel, column) pairs.
        n: samples per column.
    """

    def __init__(self, data: ReplayData, mask: np.ndarray, cols: Sequence[Column]):
        self.data, self.mask, self.cols = data, mask, list(cols)
        self.idx = np.flatnonzero(mask)
        self.n = int(self.idx.size)
        self.y = np.stack([data.measured[c][self.idx, j] / data.sigma[c][j] for c, j in self.cols]) if self.cols \
            else np.zeros((0, self.n))

    @property
    def size(self) -> int:
        """Number of residuals."""
        return len(self.cols) * self.n

    def weighted(self, outputs: dict[str, np.ndarray]) -> np.ndarray:
        """(C, len(cols) * n) weighted residuals of (C, T, D) outputs."""
        C = next(iter(outputs.values())).shape[0]
        out = np.empty((C, len(self.cols), self.n))
        for k, (c, j) in enumerate(self.cols):
            out[:, k] = self.y[k][None, :] - outputs[c][:, self.idx, j] / self.data.sigma[c][j]
        return out.reshape(C, -1)

    def rss(self, outputs: dict[str, np.ndarray]) -> np.ndarray:
        """(C,) weighted residual sums of squares."""
        r = self.weighted(outputs)
        return np.einsum("ck,ck->c", r, r)
