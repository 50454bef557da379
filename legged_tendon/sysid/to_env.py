"""Fitted workbench effects -> simulator config overrides (the ``plant`` section), and back.

The simulator's plant (``kernels/plant_effects_ref.py``, ``envs/base/domain_rand.py``) implements a
subset of the effect library with the same equations, so a fitted model can be simulated:

* ``dead_zone`` (motor i): ``plant.deadband[i] = delta`` (N*m), same equation.
* ``coulomb_viscous`` (joint j): ``plant.coulomb[j] = F_c`` (N*m), ``plant.viscous[j] = b``
  (N*m*s/rad), same equation (tanh(qd / SIGN_VELOCITY)).
* ``stribeck`` (joint j): F_c and b as above; the break-away excess dF has no simulator term and is
  dropped (noted).
* ``tendon_stiffness`` (tendon motor i): ``plant.stiffness_scale``. The env has one tendon stiffness
  K for all tendons: s = 1 / mean(1 / s_i), the mean compliance (noted when the s_i differ).
* ``delay`` (motor i): ``plant.extra_delay_steps``. The env delays the *action* of every joint by
  whole policy steps: round(mean d / policy dt) (noted). A separately measured action delay
  (``action_delay_s``) takes precedence.
* ``sensor_offset_scale``: nothing; a sensor effect changes the measurement, not the physics (noted).

Every other effect (motor lag, saturations, coupling error, efficiency, capstan friction, slack,
backlash) has no counterpart in the simulator: ValueError with ``strict=True`` (default), else it is
left out and named in the notes. The overrides always set the whole plant section (zeros for absent
effects), so they replace a plant configured before them. Rounding: ``floor(x + 0.5)``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from legged_tendon.assets.actuator_params import ActuatorParams
from legged_tendon.kernels.plant_effects import per_joint
from legged_tendon.sysid.effects import EffectInstance, get_effect

SIMULATED = ("dead_zone", "coulomb_viscous", "stribeck", "tendon_stiffness", "delay")
MEASUREMENT_ONLY = ("sensor_offset_scale",)
PLANT_KEYS = ("plant.enabled", "plant.deadband", "plant.coulomb", "plant.viscous", "plant.extra_delay_steps",
              "plant.stiffness_scale")


@dataclass(frozen=True)
class EnvEffects:
    """Env config overrides for a fitted model.

    Attributes:
        overrides: dotted-key overrides of the ``plant`` section (``resolve(cfg, overrides)``).
        notes: what was approximated or left out, one sentence each.
    """

    overrides: dict[str, Any]
    notes: tuple[str, ...]


def _entries(effects: Sequence[EffectInstance | Mapping[str, Any]], joint_names: Sequence[str]
             ) -> list[tuple[str, int, dict[str, float]]]:
    """(name, column, params) for effect instances or ``[[effects]]`` entries ({name, joint, params})."""
    names = list(joint_names)
    out = []
    for e in effects:
        if isinstance(e, EffectInstance):
            if not 0 <= e.joint < len(names):
                raise ValueError(f"effect {e.name!r}: column {e.joint} outside the {len(names)} joints")
            out.append((e.name, int(e.joint), e.effect.to_dict(e.theta)))
            continue
        if not isinstance(e, Mapping) or not {"name", "joint", "params"} <= set(e):
            raise ValueError(f"effects: expected EffectInstance or a dict with name, joint, params; got {e!r}")
        if e["joint"] not in names:
            raise ValueError(f"effect {e['name']!r}: unknown joint {e['joint']!r} (joints: {', '.join(names)})")
        eff = get_effect(str(e["name"]))
        out.append((eff.name, names.index(e["joint"]), eff.to_dict(eff.to_vector(dict(e["params"])))))
    return out


def round_half_up(x: float) -> int:
    """floor(x + 0.5): the rounding used for delays in whole steps."""
    return math.floor(x + 0.5)


def fitted_to_overrides(effects: Sequence[EffectInstance | Mapping[str, Any]], joint_names: Sequence[str],
                        params: ActuatorParams, policy_dt: float, *, action_delay_s: float | None = None,
                        strict: bool = True) -> EnvEffects:
    """Env ``plant`` overrides that simulate fitted effects (see the module table).

    Args:
        effects: fitted ``EffectInstance``s (``FitResult.instances``) or ``[[effects]]`` entries
            (``ActuatorParams.effects``: {"name", "joint", "params"}).
        joint_names: the D column names (left leg then right).
        params: actuator parameters (which motors drive a tendon).
        policy_dt: the env's control period, s (delays become whole policy steps).
        action_delay_s: a delay of the policy's action measured separately (s); overrides a fitted
            ``delay`` effect.
        strict: raise ValueError for an effect the simulator cannot represent (else note it).

    Raises:
        ValueError: bad policy_dt, unknown joints or effects, duplicates, or (strict) an effect
            without a simulator counterpart.
    """
    if not (policy_dt > 0 and math.isfinite(policy_dt)):
        raise ValueError(f"policy_dt: expected a period > 0 s, got {policy_dt!r}")
    if action_delay_s is not None and not (action_delay_s >= 0 and math.isfinite(action_delay_s)):
        raise ValueError(f"action_delay_s: expected a delay >= 0 s, got {action_delay_s!r}")
    D = len(joint_names)
    M = params.joints_per_leg
    if D % M:
        raise ValueError(f"joint_names: {D} joints do not fit {M} joints per leg")
    tendon = np.tile(params.tendon_stage > 0, D // M)
    dead, coul, visc = np.zeros(D), np.zeros(D), np.zeros(D)
    stiff: list[float] = []
    delays: list[float] = []
    notes: list[str] = []
    seen: set[tuple[str, int]] = set()
    friction: set[int] = set()
    for name, j, p in _entries(effects, joint_names):
        where = f"{name}@{joint_names[j]}"
        if (name, j) in seen:
            raise ValueError(f"effects: {where} is given twice")
        seen.add((name, j))
        if name == "dead_zone":
            dead[j] = p["delta"]
        elif name in ("coulomb_viscous", "stribeck"):
            if j in friction:
                raise ValueError(f"effects: two friction models on {joint_names[j]} (coulomb_viscous and stribeck)")
            friction.add(j)
            coul[j], visc[j] = p["F_c"], p["b"]
            if name == "stribeck" and p["dF"] > 0:
                notes.append(f"{where}: the simulator has no Stribeck term; dF = {p['dF']:.3g} N*m dropped "
                             f"(F_c = {p['F_c']:.3g} N*m, b = {p['b']:.3g} N*m*s/rad kept)")
        elif name == "tendon_stiffness":
            if not tendon[j]:
                raise ValueError(f"effects: {where}: {joint_names[j]} has no tendon")
            stiff.append(p["s"])
        elif name == "delay":
            delays.append(p["d"])
        elif name in MEASUREMENT_ONLY:
            notes.append(f"{where}: a sensor effect changes the measurement, not the physics: nothing to simulate")
        elif strict:
            raise ValueError(f"effects: {where} has no counterpart in the simulator's plant "
                             f"(simulated: {', '.join(SIMULATED)})")
        else:
            notes.append(f"{where}: no counterpart in the simulator's plant; left out")
    scale = 1.0
    if stiff:
        scale = 1.0 / float(np.mean(1.0 / np.asarray(stiff)))
        if max(stiff) - min(stiff) > 1e-9:
            notes.append(f"tendon_stiffness: {len(stiff)} fitted values {min(stiff):.4g}..{max(stiff):.4g}; the env has "
                         f"one tendon stiffness, s = 1 / mean(1/s_i) = {scale:.4g}")
    steps = 0
    if action_delay_s is not None:
        steps = round_half_up(action_delay_s / policy_dt)
        if delays:
            notes.append("delay: the measured action delay is used instead of the fitted command delays")
    elif delays:
        d = float(np.mean(delays))
        steps = round_half_up(d / policy_dt)
        notes.append(f"delay: the env delays the action of every joint by whole policy steps: mean d = {d * 1e3:.3g} ms "
                     f"-> {steps} step(s) of {policy_dt * 1e3:.3g} ms")
    overrides = {"plant.enabled": True, "plant.deadband": dead.tolist(), "plant.coulomb": coul.tolist(),
                 "plant.viscous": visc.tolist(), "plant.extra_delay_steps": steps, "plant.stiffness_scale": scale}
    return EnvEffects(overrides, tuple(notes))


def plant_to_effects(plant: Mapping[str, Any], joint_names: Sequence[str], params: ActuatorParams,
                     policy_dt: float) -> list[dict[str, Any]]:
    """The effects a configured plant has, as ``[[effects]]``-style entries (the inverse of
    :func:`fitted_to_overrides`): dead_zone per motor with a non-zero band, coulomb_viscous per joint
    with friction, tendon_stiffness per tendon motor when the scale is not 1, and one ``delay`` entry
    with ``joint = "all"`` (the action delay, s) when extra delay steps are set.

    Args:
        plant: ``plant.*`` overrides (dotted keys, e.g. ``experiments.PLANT``); missing keys take the
            config's defaults (no effect). A plant with ``plant.enabled`` false has no effects.
    """
    D = len(joint_names)
    M = params.joints_per_leg
    if D % M:
        raise ValueError(f"joint_names: {D} joints do not fit {M} joints per leg")
    get = lambda k, default: plant.get(f"plant.{k}", default)
    if not get("enabled", False):
        return []
    dead = per_joint("deadband", get("deadband", 0.0), D)
    coul = per_joint("coulomb", get("coulomb", 0.0), D)
    visc = per_joint("viscous", get("viscous", 0.0), D)
    scale = float(get("stiffness_scale", 1.0))
    steps = int(get("extra_delay_steps", 0))
    if not scale > 0 or steps < 0:
        raise ValueError(f"plant: stiffness_scale must be > 0 and extra_delay_steps >= 0, got {scale}, {steps}")
    tendon = np.tile(params.tendon_stage > 0, D // M)
    out: list[dict[str, Any]] = []
    for j, n in enumerate(joint_names):
        if dead[j] > 0:
            out.append({"name": "dead_zone", "joint": n, "params": {"delta": float(dead[j])}})
        if coul[j] > 0 or visc[j] > 0:
            out.append({"name": "coulomb_viscous", "joint": n, "params": {"F_c": float(coul[j]), "b": float(visc[j])}})
        if tendon[j] and scale != 1.0:
            out.append({"name": "tendon_stiffness", "joint": n, "params": {"s": scale}})
    if steps:
        out.append({"name": "delay", "joint": "all", "params": {"d": steps * policy_dt}})
    return out
