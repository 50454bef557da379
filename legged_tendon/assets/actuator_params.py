"""Actuator parameter file (``actuators.toml``): loading, validation, provenance and writing.

Every number in the file is an inline table ``{value, unit, source}``; the loader keeps the
``source`` strings so that a fitted parameter can be written back with its provenance. The
loaded object is frozen: use :meth:`ActuatorParams.replace` to derive a changed copy.

Units: m, N/m, N*m, rad/s, W, dimensionless ratios.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from legged_tendon.actuator.modes import BOUND_MODES, BOX_MAPPINGS, DELTA_SIGNS
from legged_tendon.kernels.transmission_ref import check_invertible

# section -> key -> (kind, expected length or None)
_SCHEMA: dict[str, dict[str, tuple[str, int | None]]] = {
    "pulleys": {"r_m_knee": ("float", None), "r_m_ankle": ("float", None),
                "r_j_knee": ("float", None), "r_j_ankle": ("float", None)},
    "ratios": {"k": ("vec", None)},
    "coupling": {"J_m2j": ("mat", None), "coupled_joints": ("ivec", None)},
    "error_model": {"K": ("float", None), "lambda": ("vec", None), "lambda_range": ("vec", 2),
                    "tendon_stage": ("ivec", None), "upstream": ("ivec", None), "r_m": ("vec", None)},
    "bound": {"mode": ("str", None), "epsilon": ("float", None), "soft_factor": ("float", None),
              "box_mapping": ("str", None), "delta_sign": ("str", None)},
    "motors": {"peak_torque": ("vec", None), "max_speed": ("vec", None), "power_limit": ("vec", None)},
}


class ActuatorParamsError(ValueError):
    """A malformed or physically implausible actuator parameter file."""


@dataclass(frozen=True)
class ActuatorParams:
    """Validated actuator-chain parameters of one robot (per leg; both legs are identical).

    Attributes:
        k: joint/motor torque ratio per joint, shape (M,).
        coupling_block: J_m2j over ``coupled_joints``, shape (C, C).
        coupled_joints: joint indices the coupling block acts on.
        K: tendon stiffness, N/m.
        lam: motor-error attenuation lambda per joint, shape (M,).
        lambda_range: physical range of lambda (lower, upper).
        tendon_stage: 0 direct drive, 1 single tendon stage, 2 cascaded on ``upstream``.
        upstream: upstream joint index of a cascaded stage (-1 if none).
        r_m: motor pulley radius per joint, m (0 for direct drive).
        bound_mode: one of ``BOUND_MODES``.
        epsilon: velocity regulariser of the power bound, rad/s.
        soft_factor: soft-limit factor of the torque_limits penalty.
        box_mapping: how the joint bound box maps into motor space (``BOX_MAPPINGS``).
        delta_sign: ``abs`` subtracts k|dtau|, ``signed`` subtracts k*dtau (paper literal).
        peak_torque, max_speed, power_limit: per motor, N*m, rad/s, W.
        pulleys: pulley radii by name, m.
        sources: provenance string per ``section.key``.
        path: file the parameters were read from (None if built in code).
        effects: effects added by the model-validation workbench (``[[effects]]`` tables), each
            ``{"name", "joint", "params": {name: value}, "units": {...}, "sources": {...}}``; the
            workbench (``legged_tendon.sysid``) checks names and parameters against its effect registry.
        effect_modules: absolute paths of Python files defining user effects (top-level
            ``effect_modules = [...]``, relative to the file that names them); imported before the
            ``[[effects]]`` are resolved (``actuator.spec.effects_from_params``).
    """

    robot: str
    k: np.ndarray
    coupling_block: np.ndarray
    coupled_joints: tuple[int, ...]
    K: float
    lam: np.ndarray
    lambda_range: tuple[float, float]
    tendon_stage: np.ndarray
    upstream: np.ndarray
    r_m: np.ndarray
    bound_mode: str
    epsilon: float
    soft_factor: float
    box_mapping: str
    delta_sign: str
    peak_torque: np.ndarray
    max_speed: np.ndarray
    power_limit: np.ndarray
    pulleys: dict[str, float] = field(default_factory=dict)
    sources: dict[str, str] = field(default_factory=dict)
    path: Path | None = None
    effects: tuple[dict[str, Any], ...] = ()
    effect_modules: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name in ("k", "coupling_block", "lam", "r_m", "peak_torque", "max_speed", "power_limit"):
            arr = np.array(getattr(self, name), dtype=np.float64)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        for name in ("tendon_stage", "upstream"):
            arr = np.array(getattr(self, name), dtype=np.int64)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "coupled_joints", tuple(int(i) for i in self.coupled_joints))
        _validate(self)

    @property
    def joints_per_leg(self) -> int:
        """Number of joints (= motors) per leg, M."""
        return int(self.k.shape[0])

    def coupling_full(self) -> np.ndarray:
        """The (M, M) coupling matrix: identity with ``coupling_block`` at ``coupled_joints``."""
        m = self.joints_per_leg
        full = np.eye(m)
        idx = np.array(self.coupled_joints)
        full[np.ix_(idx, idx)] = self.coupling_block
        return full

    def torque_map(self) -> np.ndarray:
        """A = diag(k) . J_full: joint torques tau_j = A tau_m (N*m), shape (M, M)."""
        return np.diag(self.k) @ self.coupling_full()

    def replace(self, **changes: Any) -> "ActuatorParams":
        """A validated copy with some fields changed (the original is never mutated)."""
        return dataclasses.replace(self, **changes)


def _fail(where: str, msg: str) -> None:
    raise ActuatorParamsError(f"{where}: {msg}")


def _validate(p: ActuatorParams) -> None:
    where = str(p.path) if p.path else "actuator params"
    m = p.k.shape[0] if p.k.ndim == 1 else 0
    if m < 1:
        _fail(where, f"ratios.k must be a non-empty list, got shape {p.k.shape}")
    for name in ("lam", "r_m", "peak_torque", "max_speed", "power_limit", "tendon_stage", "upstream"):
        arr = getattr(p, name)
        if arr.shape != (m,):
            _fail(where, f"{name} must have {m} entries (one per joint), got shape {arr.shape}")
    for name in ("k", "coupling_block", "lam", "r_m", "peak_torque", "max_speed", "power_limit"):
        if not np.all(np.isfinite(getattr(p, name))):
            _fail(where, f"{name} contains NaN or inf")
    c = len(p.coupled_joints)
    if p.coupling_block.shape != (c, c):
        _fail(where, f"coupling.J_m2j must be {c}x{c} for coupled_joints {list(p.coupled_joints)}, "
                     f"got shape {p.coupling_block.shape}")
    if len(set(p.coupled_joints)) != c or any(not 0 <= j < m for j in p.coupled_joints):
        _fail(where, f"coupling.coupled_joints must be distinct indices in [0, {m}), got {list(p.coupled_joints)}")
    if np.any(p.k <= 0):
        _fail(where, f"ratios.k must be > 0, got {p.k.tolist()}")
    if not (math.isfinite(p.K) and p.K > 0):
        _fail(where, f"error_model.K must be a positive stiffness in N/m, got {p.K}")
    if p.K < 1e3:
        _fail(where, f"error_model.K = {p.K} N/m is implausibly soft for a tendon (N/mm given instead of N/m?)")
    lo, hi = p.lambda_range
    if not 0.0 <= lo <= hi < 1.0:
        _fail(where, f"error_model.lambda_range must satisfy 0 <= lo <= hi < 1, got {list(p.lambda_range)}")
    if np.any(p.lam < 0) or np.any(p.lam >= 1):
        _fail(where, f"error_model.lambda must be in [0, 1), got {p.lam.tolist()}")
    tendon = p.tendon_stage > 0
    if np.any((p.lam[tendon] < lo - 1e-12) | (p.lam[tendon] > hi + 1e-12)):
        _fail(where, f"error_model.lambda of tendon joints {p.lam[tendon].tolist()} outside lambda_range {[lo, hi]}")
    if np.any((p.tendon_stage < 0) | (p.tendon_stage > 2)):
        _fail(where, f"error_model.tendon_stage entries must be 0, 1 or 2, got {p.tendon_stage.tolist()}")
    for j in range(m):
        up = int(p.upstream[j])
        if p.tendon_stage[j] == 2:
            if not 0 <= up < m or up == j or p.tendon_stage[up] != 1:
                _fail(where, f"error_model.upstream[{j}] = {up} must name a single-stage tendon joint")
        elif up != -1:
            _fail(where, f"error_model.upstream[{j}] must be -1 for a joint that is not cascaded")
        if p.tendon_stage[j] > 0 and not p.r_m[j] > 0:
            _fail(where, f"error_model.r_m[{j}] must be > 0 for a tendon joint, got {p.r_m[j]}")
    if np.any(p.r_m > 0.5):
        _fail(where, f"error_model.r_m {p.r_m.tolist()} m: implausible pulley radius (mm given instead of m?)")
    if p.bound_mode not in BOUND_MODES:
        _fail(where, f"bound.mode must be one of {BOUND_MODES}, got {p.bound_mode!r}")
    if p.box_mapping not in BOX_MAPPINGS:
        _fail(where, f"bound.box_mapping must be one of {BOX_MAPPINGS}, got {p.box_mapping!r}")
    if p.delta_sign not in DELTA_SIGNS:
        _fail(where, f"bound.delta_sign must be one of {DELTA_SIGNS}, got {p.delta_sign!r}")
    if not p.epsilon > 0:
        _fail(where, f"bound.epsilon must be > 0 rad/s, got {p.epsilon}")
    if not 0 < p.soft_factor <= 1:
        _fail(where, f"bound.soft_factor must be in (0, 1], got {p.soft_factor}")
    for name in ("peak_torque", "max_speed", "power_limit"):
        if np.any(getattr(p, name) <= 0):
            _fail(where, f"motors.{name} must be > 0, got {getattr(p, name).tolist()}")
    if np.any(p.max_speed > 2000):
        _fail(where, f"motors.max_speed {p.max_speed.tolist()}: implausible (rpm or deg/s given instead of rad/s?)")
    if p.pulleys:
        _check_pulley_ratios(p, where)
    # invertibility of the torque map
    try:
        check_invertible(p.torque_map(), "coupling.J_m2j (with ratios.k)")
    except ValueError as exc:
        _fail(where, str(exc))


def _check_pulley_ratios(p: ActuatorParams, where: str) -> None:
    r = p.pulleys
    k_knee = r["r_j_knee"] / r["r_m_knee"]
    k_ankle = r["r_j_knee"] * r["r_j_ankle"] / (r["r_m_knee"] * r["r_m_ankle"])
    m = p.joints_per_leg
    if m == 5:
        for j, (name, kk) in ((3, ("knee", k_knee)), (4, ("ankle", k_ankle))):
            if abs(p.k[j] - kk) > 1e-6 * kk:
                _fail(where, f"ratios.k[{j}] = {p.k[j]} disagrees with the {name} pulley radii ({kk:.6g})")


def _unpack_effects(doc: dict, where: str) -> tuple[dict[str, Any], ...]:
    """The optional ``[[effects]]`` tables: name, joint and {value, unit, source} parameters."""
    raw = doc.get("effects", [])
    if not isinstance(raw, list) or not all(isinstance(e, dict) for e in raw):
        _fail(where, "[[effects]] must be an array of tables (write each effect as an [[effects]] table)")
    out = []
    for i, entry in enumerate(raw):
        tag = f"[[effects]] #{i + 1}"
        name, joint = entry.get("name"), entry.get("joint")
        if not isinstance(name, str) or not name.isidentifier():
            _fail(where, f"{tag}: 'name' must be an effect name (identifier), got {name!r}")
        if not isinstance(joint, str) or not joint:
            _fail(where, f"{tag} ({name}): 'joint' must be a joint name, got {joint!r}")
        params, units, sources = {}, {}, {}
        for key, val in entry.items():
            if key in ("name", "joint"):
                continue
            if not isinstance(val, dict) or "value" not in val or "source" not in val or set(val) - {"value", "unit", "source"}:
                _fail(where, f"{tag} ({name}).{key} must be a table {{value = ..., unit = ..., source = ...}}")
            v = val["value"]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                _fail(where, f"{tag} ({name}).{key} value must be a finite number, got {v!r}")
            params[key], units[key], sources[key] = float(v), str(val.get("unit", "")), str(val["source"])
        if not params:
            _fail(where, f"{tag} ({name}): no parameters")
        out.append({"name": name, "joint": joint, "params": params, "units": units, "sources": sources})
    return tuple(out)


def _unpack(doc: dict, where: str) -> tuple[dict[str, dict[str, Any]], dict[str, str]]:
    known_top = set(_SCHEMA) | {"schema_version", "robot", "effects", "effect_modules"}
    for key in doc:
        if key not in known_top:
            _fail(where, f"unknown section or key {key!r} (known: {sorted(known_top)})")
    values: dict[str, dict[str, Any]] = {}
    sources: dict[str, str] = {}
    for section, keys in _SCHEMA.items():
        if section not in doc:
            _fail(where, f"missing section [{section}]")
        sec = doc[section]
        for key in sec:
            if key not in keys:
                _fail(where, f"unknown key [{section}].{key} (known: {sorted(keys)})")
        values[section] = {}
        for key, (kind, length) in keys.items():
            if key not in sec:
                _fail(where, f"missing key [{section}].{key}")
            entry = sec[key]
            if not isinstance(entry, dict) or "value" not in entry or "source" not in entry:
                _fail(where, f"[{section}].{key} must be a table {{value = ..., unit = ..., source = ...}}")
            extra = set(entry) - {"value", "unit", "source"}
            if extra:
                _fail(where, f"[{section}].{key} has unknown fields {sorted(extra)}")
            v = entry["value"]
            try:
                if kind == "float":
                    if isinstance(v, bool) or not isinstance(v, (int, float)):
                        raise TypeError
                    v = float(v)
                elif kind == "str":
                    if not isinstance(v, str):
                        raise TypeError
                elif kind == "ivec":
                    if not all(isinstance(x, int) and not isinstance(x, bool) for x in v):
                        raise TypeError
                    v = list(v)
                else:
                    v = np.asarray(v, dtype=np.float64)
            except (TypeError, ValueError):
                _fail(where, f"[{section}].{key} has the wrong type for a {kind}: {v!r}")
            if length is not None and len(v) != length:
                _fail(where, f"[{section}].{key} must have {length} entries, got {len(v)}")
            values[section][key] = v
            sources[f"{section}.{key}"] = str(entry["source"])
    if doc.get("schema_version", 1) != 1:
        _fail(where, f"schema_version {doc.get('schema_version')} is not supported (expected 1)")
    return values, sources


def _read_doc(path: Path, seen: tuple[Path, ...] = ()) -> dict:
    """The TOML document of ``path`` with its ``base = "<file>"`` chain merged in: the base's sections, this
    file's entries on top (key by key), the base's ``[[effects]]`` followed by this file's."""
    try:
        with path.open("rb") as f:
            doc = tomllib.load(f)
    except FileNotFoundError:
        raise ActuatorParamsError(f"{path}: file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ActuatorParamsError(f"{path}: not valid TOML ({exc})") from None
    mods = doc.get("effect_modules", [])
    if not isinstance(mods, list) or not all(isinstance(m, str) and m for m in mods):
        raise ActuatorParamsError(f"{path}: 'effect_modules' must be a list of Python file paths, got {mods!r}")
    doc["effect_modules"] = [str((path.parent / m).expanduser().resolve()) for m in mods]
    if "base" not in doc:
        return doc
    base = doc.pop("base")
    if not isinstance(base, str) or not base:
        raise ActuatorParamsError(f"{path}: 'base' must name another actuator file, got {base!r}")
    base_path = (path.parent / base).resolve()
    if base_path in seen or base_path == path.resolve() or len(seen) > 8:
        raise ActuatorParamsError(f"{path}: 'base' files form a cycle ({base_path})")
    merged = _read_doc(base_path, seen + (path.resolve(),))
    for key, val in doc.items():
        if key in ("effects", "effect_modules"):
            merged[key] = list(merged.get(key, [])) + list(val) if isinstance(val, list) else val
        elif isinstance(val, dict) and isinstance(merged.get(key), dict):
            merged[key] = {**merged[key], **val}
        else:
            merged[key] = val
    return merged


def load_actuator_params(path: str | Path) -> ActuatorParams:
    """Read and validate an ``actuators.toml`` (with its ``base`` file, if it names one); raises
    ActuatorParamsError with a one-line reason."""
    path = Path(path)
    doc = _read_doc(path)
    v, sources = _unpack(doc, str(path))
    lr = v["error_model"]["lambda_range"]
    return ActuatorParams(
        robot=str(doc.get("robot", path.parent.name)),
        k=v["ratios"]["k"],
        coupling_block=v["coupling"]["J_m2j"],
        coupled_joints=tuple(v["coupling"]["coupled_joints"]),
        K=v["error_model"]["K"],
        lam=v["error_model"]["lambda"],
        lambda_range=(float(lr[0]), float(lr[1])),
        tendon_stage=v["error_model"]["tendon_stage"],
        upstream=v["error_model"]["upstream"],
        r_m=v["error_model"]["r_m"],
        bound_mode=v["bound"]["mode"],
        epsilon=v["bound"]["epsilon"],
        soft_factor=v["bound"]["soft_factor"],
        box_mapping=v["bound"]["box_mapping"],
        delta_sign=v["bound"]["delta_sign"],
        peak_torque=v["motors"]["peak_torque"],
        max_speed=v["motors"]["max_speed"],
        power_limit=v["motors"]["power_limit"],
        pulleys={k: float(x) for k, x in v["pulleys"].items()},
        sources=sources,
        path=path,
        effects=_unpack_effects(doc, str(path)),
        effect_modules=tuple(dict.fromkeys(doc.get("effect_modules", []))),
    )
