"""A least-squares problem over the parameters of some effect instances on top of a fixed model.

Parameters are normalised per entry, x = (theta - null) / scale (``Param.scale``), so that step sizes
and trust regions mean the same for N*m, rad and s. Evaluation is vectorised: ``evaluate(X)`` runs
the chain once for all rows of X (finite-difference Jacobians, grids, populations).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from legged_tendon.actuator.effects import EffectInstance
from legged_tendon.sysid.model import Model, Objective

FD_STEP = 1e-3  # forward-difference step in normalised units


class Problem:
    """Weighted residuals of ``base`` + ``free`` (the free instances' parameters are the unknowns).

    Args:
        base: the fixed model (its instances keep their parameters).
        free: instances whose parameters are fitted (their ``theta`` is the starting point).
        objective: which columns and samples enter the residual.
        fixed: optional per-parameter mask of entries held at their start value.
    """

    def __init__(self, base: Model, free: Sequence[EffectInstance], objective: Objective,
                 fixed: np.ndarray | None = None):
        self.base, self.free, self.obj = base, list(free), objective
        self.sizes = [len(inst.effect.params) for inst in self.free]
        self.null = np.concatenate([inst.effect.null() for inst in self.free])
        self.scale = np.concatenate([inst.effect.scales() for inst in self.free])
        self.theta_lo = np.concatenate([inst.effect.lower() for inst in self.free])
        self.theta_hi = np.concatenate([inst.effect.upper() for inst in self.free])
        self.lo = (self.theta_lo - self.null) / self.scale
        self.hi = (self.theta_hi - self.null) / self.scale
        self.x0 = self.to_x(np.concatenate([inst.theta for inst in self.free]))
        self.names = [f"{inst.label(base.data.joint_names)}.{p.name}" for inst in self.free for p in inst.effect.params]
        self.units = [p.unit for inst in self.free for p in inst.effect.params]
        given = np.zeros(self.x0.size, dtype=bool) if fixed is None else np.asarray(fixed, dtype=bool)
        # an integer design parameter (the cogging period) is chosen by the screening's grid and held there
        self.discrete = np.concatenate([inst.effect.discrete() for inst in self.free]) if self.free else given.copy()
        self.fixed = given | self.discrete
        self._cache: tuple[np.ndarray, np.ndarray] | None = None
        self.evaluations = 0

    @property
    def size(self) -> int:
        return int(self.x0.size)

    def free_part(self, x_start: np.ndarray):
        """(index of the entries an optimiser may move, embed) for a start ``x_start``: ``embed(z)`` is the full
        vector with those entries z and the fixed ones (``fixed``: given or discrete) at their start value."""
        idx = np.flatnonzero(~self.fixed)
        base = np.asarray(x_start, dtype=np.float64).copy()

        def embed(z: np.ndarray) -> np.ndarray:
            x = base.copy()
            x[idx] = z
            return x

        return idx, embed

    def to_theta(self, x: np.ndarray) -> np.ndarray:
        """Physical parameters of scaled ones; clipped to the bounds, which the round trip through the scaling
        can miss by a rounding error (a grid point at a bound must stay a valid parameter)."""
        return np.clip(self.null + np.asarray(x) * self.scale, self.theta_lo, self.theta_hi)

    def to_x(self, theta: np.ndarray) -> np.ndarray:
        return (np.asarray(theta, dtype=np.float64) - self.null) / self.scale

    def split(self, theta: np.ndarray) -> list[np.ndarray]:
        """Per-instance parameter blocks of a (C, P) array."""
        out, i = [], 0
        for s in self.sizes:
            out.append(theta[:, i: i + s])
            i += s
        return out

    def instances(self, x: np.ndarray) -> list[EffectInstance]:
        th = self.split(self.to_theta(x)[None, :])
        return [inst.with_theta(t[0]) for inst, t in zip(self.free, th)]

    def evaluate(self, X: np.ndarray) -> np.ndarray:
        """(C, N) weighted residuals for normalised parameter rows X (C, P)."""
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        X = np.clip(X, self.lo, self.hi)
        theta = self.to_theta(X)
        out = self.base.predict_with(self.free, self.split(theta), C=X.shape[0])
        self.evaluations += X.shape[0]
        return self.obj.weighted(out)

    def fun(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        if self._cache is not None and np.array_equal(self._cache[0], x):
            return self._cache[1]
        r = self.evaluate(x[None, :])[0]
        self._cache = (x.copy(), r)
        return r

    def cost(self, x: np.ndarray) -> float:
        r = self.fun(x)
        return float(r @ r)

    def jac(self, x: np.ndarray, step: float = FD_STEP) -> np.ndarray:
        """(N, P) forward-difference Jacobian (steps inward at the bounds; fixed entries get 0)."""
        x = np.asarray(x, dtype=np.float64)
        r0 = self.fun(x)
        h = np.where(x + step <= self.hi, step, -step)
        X = np.repeat(x[None, :], x.size, axis=0) + np.diag(h)
        R = self.evaluate(X)
        J = ((R - r0[None, :]) / h[:, None]).T
        J[:, self.fixed] = 0.0
        return J
