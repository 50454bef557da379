"""Residual views and the small statistics the effects' signature tests are built from.

Every helper ignores samples outside the view's mask (NaN-free inputs are assumed inside it) and
returns plain NumPy data that :mod:`legged_tendon.sysid.plots` can draw.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from legged_tendon.actuator.numpy_chain import ChainInputs, Signals


@dataclass(frozen=True)
class ResidualView:
    """Residuals of the current model on one split, for the signature tests.

    Attributes:
        inputs: the chain inputs of the log.
        signals: the current model's chain signals (C = 1).
        residual: channel -> (T, D) measured minus predicted (N*m or rad).
        sigma: channel -> (D,) noise scale of the channel's columns.
        mask: (T,) samples to use.
    """

    inputs: ChainInputs
    signals: Signals
    residual: dict[str, np.ndarray]
    sigma: dict[str, np.ndarray]
    mask: np.ndarray

    def r(self, channel: str, col: int) -> np.ndarray:
        """Residual of one column on the mask (n,)."""
        return self.residual[channel][self.mask, col]

    def x(self, arr: np.ndarray, col: int) -> np.ndarray:
        """A (T, D) input or a (1, T, D) signal, one column on the mask (n,)."""
        a = arr[0] if arr.ndim == 3 else arr
        return a[self.mask, col]

    def has(self, channel: str) -> bool:
        return channel in self.residual


def corr(a: np.ndarray, b: np.ndarray) -> float:
    """Pearson correlation (0 if either is constant)."""
    a = a - a.mean()
    b = b - b.mean()
    den = np.sqrt((a @ a) * (b @ b))
    return float(a @ b / den) if den > 0 else 0.0


def symmetric_log_edges(x: np.ndarray, n: int = 12, smallest: float = 0.01) -> np.ndarray:
    """Bin edges symmetric about 0, geometric in |x| from ``smallest`` to the 99.5 % quantile of |x|
    (resolves the low-speed region of friction curves)."""
    top = max(float(np.quantile(np.abs(x), 0.995)), 2 * smallest)
    pos = np.geomspace(smallest, top, n)
    return np.concatenate([-pos[::-1], [0.0], pos])


def binned(x: np.ndarray, y: np.ndarray, bins: int = 25, lo: float | None = None,
           hi: float | None = None, edges: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Mean and standard error of y in bins of x (equal width unless ``edges`` are given; bins with
    fewer than 5 samples are dropped)."""
    if edges is None:
        lo = float(np.quantile(x, 0.005)) if lo is None else lo
        hi = float(np.quantile(x, 0.995)) if hi is None else hi
        if not hi > lo:
            hi = lo + 1.0
        edges = np.linspace(lo, hi, bins + 1)
    edges = np.asarray(edges, dtype=np.float64)
    bins = edges.size - 1
    idx = np.clip(np.digitize(x, edges) - 1, 0, bins - 1)
    cnt = np.bincount(idx, minlength=bins).astype(float)
    s = np.bincount(idx, weights=y, minlength=bins)
    s2 = np.bincount(idx, weights=y * y, minlength=bins)
    keep = cnt >= 5
    mean = s[keep] / cnt[keep]
    var = np.maximum(s2[keep] / cnt[keep] - mean**2, 0.0)
    centers = 0.5 * (edges[1:] + edges[:-1])[keep]
    return {"x": centers, "y": mean, "err": np.sqrt(var / cnt[keep])}


def ccf(x: np.ndarray, y: np.ndarray, maxlag: int) -> tuple[np.ndarray, np.ndarray]:
    """Normalised cross-correlation rho(k) = corr(x[t], y[t - k]) for k in [-maxlag, maxlag]."""
    x = (x - x.mean()) / (x.std() or 1.0)
    y = (y - y.mean()) / (y.std() or 1.0)
    n = x.shape[0]
    lags = np.arange(-maxlag, maxlag + 1)
    out = np.empty(lags.shape[0])
    for i, k in enumerate(lags):
        if k >= 0:
            out[i] = x[k:] @ y[: n - k] / n
        else:
            out[i] = x[: n + k] @ y[-k:] / n
    return lags, out


def reversals(v: np.ndarray, mask: np.ndarray, min_speed: float) -> tuple[np.ndarray, np.ndarray]:
    """Indices where v changes sign between two samples with |v| >= min_speed (hysteretic sign).

    Returns (up, down): reversals from negative to positive and from positive to negative velocity.
    """
    s = np.zeros(v.shape[0])
    state = 0.0
    for t, val in enumerate(v):
        if val >= min_speed:
            state = 1.0
        elif val <= -min_speed:
            state = -1.0
        s[t] = state
    ds = np.diff(s)
    up = np.flatnonzero(ds > 0) + 1
    down = np.flatnonzero(ds < 0) + 1
    keep = lambda idx: idx[mask[idx]] if idx.size else idx
    return keep(up), keep(down)


def event_locked(y: np.ndarray, events: np.ndarray, window: int, valid: np.ndarray) -> np.ndarray:
    """Mean of y[e - window .. e + window] over events whose whole window is valid, (2*window+1,)."""
    T = y.shape[0]
    rows = [y[e - window: e + window + 1] for e in events
            if e - window >= 0 and e + window < T and valid[e - window: e + window + 1].all()]
    if not rows:
        return np.full(2 * window + 1, np.nan)
    return np.mean(rows, axis=0)


def plane(x: np.ndarray, y: np.ndarray, z: np.ndarray, bins: int = 16) -> dict[str, np.ndarray]:
    """Mean of z on a bins x bins grid over (x, y) (NaN where fewer than 3 samples)."""
    xe = np.linspace(x.min(), x.max() + 1e-12, bins + 1)
    ye = np.linspace(y.min(), y.max() + 1e-12, bins + 1)
    ix = np.clip(np.digitize(x, xe) - 1, 0, bins - 1)
    iy = np.clip(np.digitize(y, ye) - 1, 0, bins - 1)
    flat = iy * bins + ix
    cnt = np.bincount(flat, minlength=bins * bins).astype(float)
    s = np.bincount(flat, weights=z, minlength=bins * bins)
    mean = np.where(cnt >= 3, s / np.maximum(cnt, 1), np.nan).reshape(bins, bins)
    return {"xedges": xe, "yedges": ye, "z": mean}


def regress(r: np.ndarray, cols: list[np.ndarray]) -> np.ndarray:
    """Least-squares coefficients of r on the given regressors (no intercept unless included)."""
    X = np.stack(cols, axis=1)
    coef, *_ = np.linalg.lstsq(X, r, rcond=None)
    return coef
