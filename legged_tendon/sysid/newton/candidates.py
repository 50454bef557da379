"""Candidate parameter sets of the whole-robot replay: validation, grids, per-world arrays, scores.

A candidate is a dict of the chain's parameters, the same the actuator-domain replay and the
simulator take; missing keys take the spec's value:

    K            tendon stiffness, N/m                                 (nominal: the actuator file's K)
    lam          motor attenuation lambda in [0, 1): a number (every tendon joint; the others keep
                 their nominal lambda, as domain randomisation does) or D numbers  (nominal: lambda)
    strength     motor strength factor: a number or D numbers          (nominal: 1)
    eps          velocity regulariser of the torque bound, rad/s       (nominal: epsilon)
    <effect>@<joint>  {parameter: value} of a library effect on a joint (e.g. ``coulomb_viscous@left_knee_pitch``:
                 ``{"F_c": 2.0}``); unnamed parameters keep the actuator file's value for an effect the
                 file has, else the effect's null. Every world simulates the union of the file's effects
                 and the effects any candidate names.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from legged_tendon.actuator.effects import EffectError, EffectInstance, get_effect
from legged_tendon.actuator.spec import ActuatorSpec
from legged_tendon.sysid.newton.shooting import WorldParams

CANDIDATE_KEYS = {"K": "N/m", "lam": "1", "strength": "1", "eps": "rad/s"}


def effect_key(key: str, joint_names: Sequence[str]) -> tuple[str, int] | None:
    """(effect name, column) of an ``<effect>@<joint>`` key, None for the chain's own keys; ValueError if bad."""
    if key in CANDIDATE_KEYS:
        return None
    name, sep, joint = key.partition("@")
    if not sep:
        raise ValueError(f"candidate: unknown parameter {key!r} (known: {', '.join(CANDIDATE_KEYS)}, or "
                         "<effect>@<joint>)")
    try:
        get_effect(name)
    except EffectError as exc:
        raise ValueError(f"candidate {key!r}: {exc}") from None
    if joint not in joint_names:
        raise ValueError(f"candidate {key!r}: unknown joint {joint!r} (joints: {', '.join(joint_names)})")
    return name, list(joint_names).index(joint)


def candidate_spec(spec: ActuatorSpec, candidates: Sequence[Mapping]) -> ActuatorSpec:
    """The spec every world runs: its effects plus (at their null) the effects the candidates name."""
    have = {(i.name, i.joint) for i in spec.effects}
    extra = []
    for cand in candidates:
        for key in cand:
            ek = effect_key(key, spec.joint_names)
            if ek is not None and ek not in have:
                have.add(ek)
                eff = get_effect(ek[0])
                extra.append(EffectInstance(eff, ek[1], eff.null()))
    return spec.with_effects(list(spec.effects) + extra) if extra else spec


def _per_joint(name: str, value, D: int) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64)
    if a.ndim == 0:
        a = np.full(D, float(a))
    if a.shape != (D,) or not np.all(np.isfinite(a)):
        raise ValueError(f"candidate {name}: expected a finite number or {D} numbers, got {value!r}")
    return a


def normalise_candidate(cand: Mapping, spec: ActuatorSpec) -> dict[str, np.ndarray | float]:
    """A candidate with every key present (the spec's defaults): K, eps floats; lam, strength (D,); theta
    (S, P) in the spec's effect layout.

    Raises:
        ValueError: unknown key, wrong size, or a value outside its physical range.
    """
    if not isinstance(cand, Mapping):
        raise ValueError(f"candidate: expected a dict of parameters, got {type(cand).__name__}")  # noqa: TRY004
    D = spec.D
    lam_nom = np.asarray(spec.lam, dtype=np.float64)
    S = max(1, len(spec.effects))
    P = max([len(i.effect.params) for i in spec.effects] + [1])
    theta = np.zeros((S, P))
    slot = {}
    for k, inst in enumerate(spec.effects):
        theta[k, : len(inst.theta)] = inst.theta
        slot[(inst.name, inst.joint)] = k
    out: dict[str, np.ndarray | float] = {"K": float(spec.K), "lam": lam_nom, "strength": np.ones(D),
                                          "eps": float(spec.eps), "theta": theta}
    for key, v in cand.items():
        ek = effect_key(key, spec.joint_names)
        if ek is None:
            continue
        if ek not in slot:
            raise ValueError(f"candidate {key!r}: the spec has no such effect (build it with candidate_spec)")
        if not isinstance(v, Mapping):
            raise ValueError(f"candidate {key!r}: expected {{parameter: value}}, got {v!r}")
        inst = spec.effects[slot[ek]]
        vals = dict(inst.effect.to_dict(inst.theta))
        vals.update({p: float(x) for p, x in v.items()})
        try:
            theta[slot[ek], : len(inst.theta)] = inst.effect.to_vector(vals)
        except EffectError as exc:
            raise ValueError(f"candidate {key!r}: {exc}") from None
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
            lam = np.where(spec.tendon, float(_per_joint("lam", v, 1)[0]), lam_nom)
        else:
            lam = _per_joint("lam", v, D)
        if np.any((lam < 0) | (lam >= 1)):
            raise ValueError(f"candidate lam: expected values in [0, 1), got {v!r}")
        out["lam"] = lam
    if "strength" in cand:
        a = _per_joint("strength", cand["strength"], D)
        if np.any(a <= 0):
            raise ValueError(f"candidate strength: expected values > 0, got {cand['strength']!r}")
        out["strength"] = a
    return out


def candidate_grid(base: Mapping | None = None, **axes: Iterable) -> list[dict]:
    """The Cartesian product of parameter axes on top of ``base``.

    ``candidate_grid(strength=[0.8, 0.9, 1.0], K=[4e4, 6e4])`` gives 6 candidates (the last axis varies
    fastest). Keys are checked against :data:`CANDIDATE_KEYS`; an empty axis is an error.
    """
    base = dict(base or {})
    unknown = sorted((set(base) | set(axes)) - set(CANDIDATE_KEYS))
    if unknown:
        raise ValueError(f"candidate_grid: unknown parameter(s) {unknown} (known: {', '.join(CANDIDATE_KEYS)}; "
                         "effect parameters go into the candidates as <effect>@<joint> dicts)")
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
    return WorldParams(K=pick("K"), lam=pick("lam"), eps=pick("eps"), strength=pick("strength"), theta=pick("theta"))


def describe(cand: Mapping) -> str:
    """Short label of a (raw) candidate: "strength=0.9, K=6e+04" ("nominal" if empty)."""
    if not cand:
        return "nominal"
    parts = []
    for k, v in cand.items():
        if isinstance(v, Mapping):
            parts.append(f"{k}(" + ", ".join(f"{p}={x:.4g}" for p, x in v.items()) + ")")
        else:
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
