"""Candidate parameter sets of the whole-robot replay: validation, grids, per-world arrays, scores.

A candidate is a dict of chain / plant parameters; missing keys take the nominal value:

    K          tendon stiffness, N/m                                   (nominal: actuators.toml K)
    lam        motor attenuation lambda in [0, 1): a number (every tendon joint; the others keep
               their nominal lambda, as domain randomisation does) or D numbers  (nominal: lambda)
    strength   motor strength factor: a number or D numbers            (nominal: 1)
    eps        velocity regulariser of the torque bound, rad/s         (nominal: epsilon)
    coulomb    joint Coulomb friction, N*m: a number or D numbers      (nominal: 0)
    viscous    joint viscous friction, N*m*s/rad: a number or D numbers (nominal: 0)
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from legged_tendon.assets.actuator_params import ActuatorParams
from legged_tendon.sysid.newton_shooting import WorldParams

CANDIDATE_KEYS = {"K": "N/m", "lam": "1", "strength": "1", "eps": "rad/s", "coulomb": "N*m", "viscous": "N*m*s/rad"}


def _per_joint(name: str, value, D: int) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64)
    if a.ndim == 0:
        a = np.full(D, float(a))
    if a.shape != (D,) or not np.all(np.isfinite(a)):
        raise ValueError(f"candidate {name}: expected a finite number or {D} numbers, got {value!r}")
    return a


def normalise_candidate(cand: Mapping, params: ActuatorParams, D: int) -> dict[str, np.ndarray | float]:
    """A candidate with every key present (nominal defaults), per-joint entries as (D,) arrays.

    Raises:
        ValueError: unknown key, wrong size, or a value outside its physical range.
    """
    if not isinstance(cand, Mapping):
        raise ValueError(f"candidate: expected a dict of parameters, got {type(cand).__name__}")  # noqa: TRY004
    unknown = sorted(set(cand) - set(CANDIDATE_KEYS))
    if unknown:
        raise ValueError(f"candidate: unknown parameter(s) {unknown} (known: {', '.join(CANDIDATE_KEYS)})")
    L = D // params.joints_per_leg
    lam_nom = np.tile(np.asarray(params.lam, dtype=np.float64), L)
    tendon = np.tile(params.tendon_stage > 0, L)
    out: dict[str, np.ndarray | float] = {"K": float(params.K), "lam": lam_nom, "strength": np.ones(D),
                                          "eps": float(params.epsilon), "coulomb": np.zeros(D), "viscous": np.zeros(D)}
    for key in ("K", "eps"):
        if key in cand:
            v = cand[key]
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not np.isfinite(v) \
                    or not v > 0:
                raise ValueError(f"candidate {key}: expected a number > 0 ({CANDIDATE_KEYS[key]}), got {v!r}")
            out[key] = float(v)
    if "lam" in cand:
        v = cand["lam"]
        if np.ndim(v) == 0:
            lam = np.where(tendon, float(_per_joint("lam", v, 1)[0]), lam_nom)
        else:
            lam = _per_joint("lam", v, D)
        if np.any((lam < 0) | (lam >= 1)):
            raise ValueError(f"candidate lam: expected values in [0, 1), got {v!r}")
        out["lam"] = lam
    for key, lo in (("strength", 0.0), ("coulomb", 0.0), ("viscous", 0.0)):
        if key in cand:
            a = _per_joint(key, cand[key], D)
            if np.any(a < lo) or (key == "strength" and np.any(a == 0)):
                raise ValueError(f"candidate {key}: expected values {'> 0' if key == 'strength' else '>= 0'}, "
                                 f"got {cand[key]!r}")
            out[key] = a
    return out


def candidate_grid(base: Mapping | None = None, **axes: Iterable) -> list[dict]:
    """The Cartesian product of parameter axes on top of ``base``.

    ``candidate_grid(strength=[0.8, 0.9, 1.0], K=[4e4, 6e4])`` gives 6 candidates (the last axis varies
    fastest). Keys are checked against :data:`CANDIDATE_KEYS`; an empty axis is an error.
    """
    base = dict(base or {})
    unknown = sorted((set(base) | set(axes)) - set(CANDIDATE_KEYS))
    if unknown:
        raise ValueError(f"candidate_grid: unknown parameter(s) {unknown} (known: {', '.join(CANDIDATE_KEYS)})")
    names = list(axes)
    values = [list(axes[n]) for n in names]
    for n, v in zip(names, values):
        if not v:
            raise ValueError(f"candidate_grid: axis {n!r} has no values")
    return [{**base, **dict(zip(names, combo))} for combo in itertools.product(*values)]


def world_params(cands: Sequence[Mapping], pairs: np.ndarray) -> WorldParams:
    """Per-world arrays for (candidate, window) pairs (n, 2) of normalised candidates."""
    c = pairs[:, 0]
    pick = lambda key: np.stack([np.asarray(cands[i][key], dtype=np.float64) for i in c])
    return WorldParams(K=pick("K"), lam=pick("lam"), eps=pick("eps"), strength=pick("strength"),
                       coulomb=pick("coulomb"), viscous=pick("viscous"))


def describe(cand: Mapping) -> str:
    """Short label of a (raw) candidate: "strength=0.9, K=6e+04" ("nominal" if empty)."""
    if not cand:
        return "nominal"
    parts = []
    for k, v in cand.items():
        parts.append(f"{k}={v:.4g}" if np.ndim(v) == 0 else f"{k}=[{', '.join(f'{x:.3g}' for x in np.ravel(v))}]")
    return ", ".join(parts)


@dataclass
class CandidateScores:
    """Costs of candidate parameter sets on one log.

    cost = sum over the cost channels (default q, qd) of ||Y - Yhat||^2 / ||Y - mean Y||^2 (Frobenius
    over the channel's columns, each centred on its mean over the split) = sum (1 - fit %/100)^2.

    Attributes:
        candidates: the candidates as given.
        train_cost, held_cost: (C,) costs on the training and the held-out split.
        channels: the cost channels.
    """

    candidates: list[dict]
    train_cost: np.ndarray
    held_cost: np.ndarray
    channels: tuple[str, ...]

    def ranking(self, split: str = "held") -> np.ndarray:
        """Candidate indices, lowest cost first."""
        cost = {"train": self.train_cost, "held": self.held_cost}[split]
        return np.argsort(cost, kind="stable")

    @property
    def best(self) -> dict:
        """The candidate with the lowest held-out cost."""
        return self.candidates[int(self.ranking()[0])]

    def format_text(self) -> str:
        head = (f"{'rank':>4s} {'held cost':>10s} {'train cost':>10s}  candidate   (cost channels: "
                f"{', '.join(self.channels)})")
        lines = [head]
        for r, i in enumerate(self.ranking()):
            cand = describe(self.candidates[i])
            lines.append(f"{r + 1:4d} {self.held_cost[i]:10.4g} {self.train_cost[i]:10.4g}  {cand}")
        return "\n".join(lines)
