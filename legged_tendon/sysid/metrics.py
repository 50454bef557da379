"""Goodness-of-fit numbers: fit %, information criteria, whiteness and cross-correlation tests."""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

from legged_tendon.sysid.evidence import ccf

MAD_TO_SIGMA = 1.4826  # sigma of a normal distribution per median absolute deviation


def robust_sigma(r: np.ndarray, order: int = 3) -> np.ndarray:
    """Noise scale of each column of r (n, k) from ``order``-th differences (white-noise calibrated:
    the variance of a k-th difference of white noise is binom(2k, k) sigma^2)."""
    d = np.diff(r, n=order, axis=0)
    med = np.median(d, axis=0)
    return MAD_TO_SIGMA * np.median(np.abs(d - med), axis=0) / np.sqrt(math.comb(2 * order, order))


def fit_percent(y: np.ndarray, yhat: np.ndarray) -> float:
    """100 (1 - ||y - yhat|| / ||y - mean(y)||) (NaN if y is constant: its variation is at the level of float
    rounding of its values, 1e-12 of their size).

    For (T, k) arrays (several columns stacked) the norms are Frobenius norms and every column is
    centred on its own mean, so a prediction that only knows each column's mean scores 0 %.
    """
    y = np.asarray(y, dtype=np.float64)
    yhat = np.asarray(yhat, dtype=np.float64)
    if y.shape != yhat.shape:
        raise ValueError(f"fit_percent: shapes differ, {y.shape} vs {yhat.shape}")
    if y.size == 0:
        return float("nan")
    den = np.linalg.norm(y - y.mean(axis=0))
    if den <= 1e-12 * np.linalg.norm(y):
        return float("nan")
    return float(100.0 * (1.0 - np.linalg.norm(y - yhat) / den))


def information_criteria(rss: float, n: int, k: int) -> tuple[float, float]:
    """Gaussian (AIC, BIC) of a least-squares fit: n ln(RSS / n) + 2k and + k ln n."""
    if n <= 0 or rss <= 0:
        raise ValueError(f"information_criteria: need n > 0 and rss > 0, got n={n}, rss={rss}")
    base = n * np.log(rss / n)
    return float(base + 2 * k), float(base + k * np.log(n))


def ljung_box(r: np.ndarray, lags: int = 20) -> tuple[float, float]:
    """Ljung-Box Q statistic and p-value of a residual series (H0: white)."""
    r = np.asarray(r, dtype=np.float64)
    n = r.shape[0]
    if n <= lags + 1:
        raise ValueError(f"ljung_box: need more than {lags + 1} samples, got {n}")
    x = r - r.mean()
    den = x @ x
    if den == 0:
        return 0.0, 1.0
    acf = np.array([x[k:] @ x[:-k] / den for k in range(1, lags + 1)])
    q = float(n * (n + 2) * np.sum(acf**2 / (n - np.arange(1, lags + 1))))
    return q, float(stats.chi2.sf(q, lags))


NOISE_AR_ORDER = 2  # sensor noise of real robots is coloured (filters, ADC); an AR(2) model covers that


def ar_fit(r: np.ndarray, order: int = NOISE_AR_ORDER) -> np.ndarray:
    """Least-squares AR(order) coefficients a of r[t] = sum_k a_k r[t-k] + e[t] (r centred)."""
    x = np.asarray(r, dtype=np.float64) - float(np.mean(r))
    n = x.shape[0]
    if n <= 4 * order + 2 or order < 1:
        return np.zeros(max(order, 0))
    X = np.column_stack([x[order - k - 1: n - k - 1] for k in range(order)])
    a = np.linalg.lstsq(X, x[order:], rcond=None)[0]
    if np.any(np.abs(np.roots(np.r_[1.0, -a])) >= 0.99):  # keep the filter stable
        return np.zeros(order)
    return a


def prewhiten(x: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Innovations x[t] - sum_k a_k x[t-k] (the first len(a) samples dropped)."""
    x = np.asarray(x, dtype=np.float64)
    p = len(a)
    if p == 0:
        return x.copy()
    out = x[p:].copy()
    for k in range(p):
        out -= a[k] * x[p - k - 1: x.shape[0] - k - 1]
    return out


def max_cross_correlation(r: np.ndarray, u: np.ndarray, maxlag: int) -> tuple[float, int]:
    """Largest |corr(r[t], u[t - k])| over k in [-maxlag, maxlag] and its lag."""

    lags, rho = ccf(np.asarray(r, float), np.asarray(u, float), maxlag)
    i = int(np.argmax(np.abs(rho)))
    return float(rho[i]), int(lags[i])


def holm(pvalues: np.ndarray, alpha: float) -> np.ndarray:
    """Holm-Bonferroni: boolean rejections (family-wise error rate <= alpha)."""
    p = np.asarray(pvalues, dtype=np.float64)
    m = p.size
    order = np.argsort(p)
    reject = np.zeros(m, dtype=bool)
    for rank, i in enumerate(order):
        if p[i] <= alpha / (m - rank):
            reject[i] = True
        else:
            break
    return reject


def holm_adjusted(pvalues: np.ndarray) -> np.ndarray:
    """Holm-adjusted p-values (monotone, capped at 1)."""
    p = np.asarray(pvalues, dtype=np.float64)
    m = p.size
    order = np.argsort(p)
    adj = np.empty(m)
    run = 0.0
    for rank, i in enumerate(order):
        run = max(run, (m - rank) * p[i])
        adj[i] = min(1.0, run)
    return adj


def benjamini_hochberg(pvalues: np.ndarray, alpha: float) -> np.ndarray:
    """Benjamini-Hochberg: boolean rejections (false-discovery rate <= alpha)."""
    p = np.asarray(pvalues, dtype=np.float64)
    m = p.size
    order = np.argsort(p)
    below = p[order] <= alpha * np.arange(1, m + 1) / m
    reject = np.zeros(m, dtype=bool)
    if below.any():
        k = int(np.flatnonzero(below).max())
        reject[order[: k + 1]] = True
    return reject
