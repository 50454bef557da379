"""Prediction backends for ``compare``: the actuator-domain replay, and the protocol others follow.

A backend turns a Log into a :class:`Prediction` (measured and predicted channels on one time base,
the split masks and the phase labels). ``compare`` only needs that, so a whole-robot backend (Newton
multiple shooting over q, qd, base states) plugs in by implementing ``Backend.predict``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from legged_tendon.actuator.effects import EffectInstance
from legged_tendon.assets.actuator_params import ActuatorParams
from legged_tendon.measurements import Log
from legged_tendon.sysid.data import ReplayConfig, ReplayData, prepare
from legged_tendon.sysid.model import Model, estimate_sigma

UNITS = {"tau_m": "N*m", "tau_j": "N*m", "enc_err": "rad", "tau_m_bound": "N*m", "tau_m_bound_lo": "N*m",
         "tau_j_safe": "N*m", "tau_j_safe_lo": "N*m"}


@dataclass
class Prediction:
    """Measured and predicted channels of one log.

    Attributes:
        backend: name of the backend that predicted.
        joint_names: column names of the (T, D) channels.
        measured, predicted: channel -> (T, D).
        splits: "train" / "held" -> (T,) bool masks (only valid samples).
        phases: (T,) phase label per sample.
        units: channel -> unit.
        checks: extra channel comparisons (same shape convention), e.g. the recomputed clip bound
            against the logged one: name -> (measured, predicted, mask).
        left_out: channel -> (D,) True for a column that the log's checks left out (a dead sensor, a flipped sign):
            not in the channel's "all" row.
    """

    backend: str
    joint_names: tuple[str, ...]
    measured: dict[str, np.ndarray]
    predicted: dict[str, np.ndarray]
    splits: dict[str, np.ndarray]
    phases: np.ndarray
    units: dict[str, str] = field(default_factory=dict)
    checks: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=dict)
    left_out: dict[str, np.ndarray] = field(default_factory=dict)


@runtime_checkable
class Backend(Protocol):
    """What ``compare`` needs from a model: a name and a prediction of a log's channels."""

    name: str

    def predict(self, log: Log) -> Prediction:  # pragma: no cover - protocol
        ...


class ActuatorBackend:
    """Actuator-domain replay: logged commands and states through the chain (+ effects).

    Args:
        params: actuator parameters (nominal model).
        instances: effects added to the chain.
        config: replay configuration.
    """

    name = "actuator"

    def __init__(self, params: ActuatorParams, instances: Sequence[EffectInstance] = (),
                 config: ReplayConfig | None = None):
        self.params, self.instances, self.config = params, tuple(instances), config or ReplayConfig()

    def model(self, log: Log | ReplayData, source: str = "") -> Model:
        """The Model on a prepared log, with noise scales set from the nominal chain's residual."""
        data = log if isinstance(log, ReplayData) else prepare(log, self.params, self.config, source)
        if not data.sigma:
            data.sigma = estimate_sigma(data, Model(data).residual())
        return Model(data, self.instances)

    def predict(self, log: Log | ReplayData, source: str = "") -> Prediction:
        m = self.model(log, source)
        return prediction_of(m, self.name)


def prediction_of(model: Model, backend: str = "actuator") -> Prediction:
    """The Prediction of a Model (plus the bound check if the log has the controller's bound: each end of the
    clip interval the log carries)."""
    d = model.data
    checks = {}
    for c in ("tau_m_bound", "tau_m_bound_lo", "tau_j_safe", "tau_j_safe_lo"):
        if c in d.log:
            checks[c] = (d.log[c], d.bound[c], d.valid)
    return Prediction(backend=backend, joint_names=d.joint_names, measured=dict(d.measured),
                      predicted=model.outputs(), splits={"train": d.train, "held": d.held}, phases=d.phases,
                      units={c: UNITS[c] for c in d.measured}, checks=checks, left_out=dict(d.left_out))


def residual_rms(pred: Prediction, split: str = "held") -> dict[str, np.ndarray]:
    """Residual RMS per channel and column on a split, (D,) each."""
    m = pred.splits[split]
    return {c: np.sqrt(np.mean((pred.measured[c][m] - pred.predicted[c][m]) ** 2, axis=0)) for c in pred.measured}
