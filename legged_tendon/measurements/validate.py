"""Validation of a :class:`Log` against the schema; every problem is one :class:`LogError` line.

Checks, in this order (the first failure is raised):
metadata (robot, rate_hz, joint_names present and well-typed; schema_version; quaternion convention;
declared units equal to the schema's), channel names (unknown channels, missing required ones), shapes
(width, equal lengths), samples (at least one; NaN/inf with the first bad index), time (strictly
increasing: first duplicated or decreasing index; rate_hz within 5 % of the median step) and
plausibility (joint angles within 2*pi rad, speeds within 200 rad/s, unit quaternions, 0/1 contacts).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from typing import Any

import numpy as np

from legged_tendon.measurements.log import Log
from legged_tendon.measurements.schema import (
    CHANNELS,
    DEFAULT_CONVENTIONS,
    OPTIONAL_META_TYPES,
    QUAT_NORM_TOL,
    SCHEMA_VERSION,
    LogError,
    component_names,
    dumps_meta,
    is_extra,
)

RATE_TOL = 0.05  # relative tolerance between rate_hz and 1 / median time step


def _src(source: str) -> str:
    return source if source else "log"


def _joint_names_error(names: Any) -> str | None:
    """Why ``names`` is not a valid joint-name list, or None."""
    if not isinstance(names, list) or not names:
        return f"'joint_names' must be a non-empty list of strings, got {names!r}"
    bad = [n for n in names if not isinstance(n, str) or not n or "," in n]
    if bad:
        return f"'joint_names' entries must be non-empty strings without commas, got {bad[0]!r}"
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        return f"'joint_names' has duplicate entry {dup!r}"
    return None


def require_joint_names(meta: dict[str, Any], source: str) -> list[str]:
    """``meta["joint_names"]`` if valid (readers need it to name per-joint columns), else LogError."""
    if "joint_names" not in meta:
        raise LogError(f"{_src(source)}: metadata missing 'joint_names' (required: robot, rate_hz, joint_names)")
    msg = _joint_names_error(meta["joint_names"])
    if msg:
        raise LogError(f"{_src(source)}: metadata {msg}")
    return list(meta["joint_names"])


def validate_meta(meta: dict[str, Any], source: str = "") -> None:
    """Check the metadata dict; LogError naming ``source`` and the offending key."""
    src = _src(source)
    if not isinstance(meta, dict):
        raise LogError(f"{src}: metadata must be a dict, got {type(meta).__name__}")
    try:
        meta = json.loads(dumps_meta(meta))  # JSON-normalised (NumPy scalars -> Python)
    except LogError as exc:
        raise LogError(f"{src}: {exc}") from None
    for key in ("robot", "rate_hz", "joint_names"):
        if key not in meta:
            raise LogError(f"{src}: metadata missing {key!r} (required: robot, rate_hz, joint_names)")
    if not isinstance(meta["robot"], str) or not meta["robot"]:
        raise LogError(f"{src}: metadata 'robot' must be a non-empty string, got {meta['robot']!r}")
    rate = meta["rate_hz"]
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not math.isfinite(rate) or rate <= 0:
        raise LogError(f"{src}: metadata 'rate_hz' must be a positive finite number (Hz), got {rate!r}")
    msg = _joint_names_error(meta["joint_names"])
    if msg:
        raise LogError(f"{src}: metadata {msg}")
    for key, typ in OPTIONAL_META_TYPES.items():
        if key in meta and meta[key] is not None and not isinstance(meta[key], typ):
            raise LogError(f"{src}: metadata {key!r} must be of type {getattr(typ, '__name__', typ)}, "
                           f"got {type(meta[key]).__name__}")
    version = meta.get("schema_version")
    if version is not None and version != SCHEMA_VERSION:
        raise LogError(f"{src}: metadata schema_version {version!r} is not supported (this reader: "
                       f"{SCHEMA_VERSION})")
    quat = (meta.get("conventions") or {}).get("quaternion")
    if quat is not None and quat != DEFAULT_CONVENTIONS["quaternion"]:
        raise LogError(f"{src}: metadata conventions.quaternion is {quat!r}; the schema stores 'xyzw' "
                       "(reorder base_quat before logging)")
    for name, unit in (meta.get("units") or {}).items():
        spec = CHANNELS.get(name)
        if spec is not None and unit != spec.unit:
            raise LogError(f"{src}: channel {name!r}: metadata unit {unit!r} but the schema requires "
                           f"{spec.unit!r} (convert the data to SI before logging)")


def drop_unknown_channels(log: Log) -> tuple[Log, list[str]]:
    """The log without its channels that are neither schema channels nor user extras (``x_...``), and
    their names: what a reader that tolerates a robot's own extra columns (battery voltage, IMU, ...)
    keeps. The input log is not changed."""
    unknown = [n for n in log.channels if n not in CHANNELS and not is_extra(n)]
    if not unknown:
        return log, []
    return Log({k: v for k, v in log.channels.items() if k not in unknown}, log.meta), unknown


def _check_names(log: Log, required: Iterable[str] | None, src: str) -> None:
    for name in log.channels:
        if name not in CHANNELS and not is_extra(name):
            raise LogError(f"{src}: unknown channel {name!r} (not in the schema; user extras must start "
                           "with 'x_')")
    needed = [n for n, s in CHANNELS.items() if s.required]
    for name in ([required] if isinstance(required, str) else required or ()):
        if name not in CHANNELS and not is_extra(name):
            raise LogError(f"{src}: required channel {name!r} is not a schema channel")
        if name not in needed:
            needed.append(name)
    for name in needed:
        if name not in log.channels:
            raise LogError(f"{src}: missing required channel {name!r} (log has: {', '.join(log.channels)})")


def _check_shapes(log: Log, num_joints: int, src: str) -> int:
    """Widths and lengths; returns T."""
    t = log.channels["time"]
    if t.ndim != 1:
        raise LogError(f"{src}: channel 'time' must be 1-D (T,), got shape {t.shape}")
    n = t.shape[0]
    for name, arr in log.channels.items():
        if name == "time":
            continue
        spec = CHANNELS.get(name)
        if arr.ndim != 2:
            raise LogError(f"{src}: channel {name!r} must be 2-D (T, width), got shape {arr.shape}")
        if spec is not None:
            width = num_joints if spec.width == "D" else spec.width
            if arr.shape[1] != width:
                what = f"D = {num_joints} joints" if spec.width == "D" else f"{width} columns"
                raise LogError(f"{src}: channel {name!r} has width {arr.shape[1]}, expected {what}")
        elif arr.shape[1] < 1:
            raise LogError(f"{src}: channel {name!r} has no columns")
        if arr.shape[0] != n:
            raise LogError(f"{src}: channel {name!r} has {arr.shape[0]} samples but 'time' has {n} "
                           "(mismatched lengths; truncated file?)")
    if n == 0:
        raise LogError(f"{src}: log has no samples")
    return n


def _where(log: Log, name: str, i: int, col: int | None = None) -> str:
    """`` sample i (component, t = ... s)`` for messages; the component is omitted for 1-D channels."""
    parts = []
    arr = log.channels[name]
    if col is not None and arr.ndim == 2:
        comps = component_names(name, arr.shape[1], log.meta.get("joint_names") or [])
        parts.append(comps[col] if col < len(comps) else f"column {col}")
    if name != "time":
        parts.append(f"t = {log.channels['time'][i]:.6g} s")
    return f" sample {i}" + (f" ({', '.join(parts)})" if parts else "")


def _check_finite(log: Log, src: str) -> None:
    for name in sorted(log.channels, key=lambda n: n != "time"):  # time first
        arr = log.channels[name]
        finite = np.isfinite(arr)
        if finite.all():
            continue
        if arr.ndim == 1:
            i = int(np.flatnonzero(~finite)[0])
            j, value = None, arr[i]
        else:
            i = int(np.flatnonzero(~finite.all(axis=1))[0])
            j = int(np.flatnonzero(~finite[i])[0])
            value = arr[i, j]
        raise LogError(f"{src}: channel {name!r}{_where(log, name, i, j)} is {value} (NaN/inf not allowed)")


def _float32_time_hint(t: np.ndarray, i: int, rate_hz: float) -> str:
    """``"; time looks like float32 ..."`` when the duplicated stamp ``t[i]`` (s) is explained by float32 storage,
    else ``""``: every stamp is exactly a float32 value (so a float32 time axis read into float64, whose
    steps are 0 or multiples of float32's spacing) and float32's resolution at ``|t[i]|`` is coarser than
    the sample period 1 / ``rate_hz`` (Hz), so consecutive samples must collide (e.g. Unix-epoch seconds)."""
    if t[i] != t[i - 1]:
        return ""  # float32 rounding keeps the order: a decreasing time is not its doing
    with np.errstate(over="ignore"):  # beyond float32's range: inf, not equal, no hint
        if not np.array_equal(t.astype(np.float32).astype(np.float64), t):
            return ""
    res = float(np.spacing(np.float32(abs(t[i]))))  # s between adjacent float32 values at |t[i]|
    if res * rate_hz <= 1.0:
        return ""
    mantissa, _, exp = f"{abs(t[i]):.2g}".partition("e")
    mag = f"{mantissa}e{int(exp)}" if exp else mantissa
    return (f"; time looks like float32 at {mag} s (resolution {res:.3g} s): store time as float64 or relative "
            "to the log's start")


def _check_time(log: Log, src: str) -> None:
    t = log.channels["time"]
    if t.shape[0] < 2:
        return
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        kind = "duplicated" if dt[i - 1] == 0 else "decreasing (non-monotonic)"
        hint = _float32_time_hint(t, i, float(log.meta["rate_hz"]))
        raise LogError(f"{src}: channel 'time' sample {i}: {kind} time {t[i]:.9g} s after {t[i - 1]:.9g} s "
                       f"(time must be strictly increasing){hint}")
    rate = float(log.meta["rate_hz"])
    med = float(np.median(dt))
    off = abs(med * rate - 1.0)
    if off > RATE_TOL:
        ratio = med * rate
        hint = next((f"; time in {unit} instead of s?" for unit, f in (("ms", 1e3), ("us", 1e6), ("ns", 1e9))
                     if abs(ratio / f - 1.0) <= RATE_TOL), "")
        raise LogError(f"{src}: metadata rate_hz = {rate:.6g} Hz is inconsistent with the median time step "
                       f"{med:.6g} s ({1.0 / med:.6g} Hz): off by {100 * off:.1f} % (> {100 * RATE_TOL:.0f} %){hint}")


def _check_plausible(log: Log, src: str) -> None:
    for name, arr in log.channels.items():
        spec = CHANNELS.get(name)
        if spec is None or spec.max_abs is None:
            continue
        over = np.abs(arr) > spec.max_abs
        if over.any():
            i, j = (int(k) for k in np.argwhere(over)[0])
            per_s = spec.unit.endswith("/s")
            # whole numbers (more than two values: 45 everywhere, or 0 and one 45, says nothing of a resolution) are
            # encoder counts; beyond twice what degrees would give, counts or scaled degrees; else degrees
            raw = "encoder counts" if spec.width == "D" else "raw sensor counts"  # joint encoders / an IMU
            deg, rad = ("degrees/s", "rad/s") if per_s else ("degrees", "radians")
            if bool(np.all(arr == np.round(arr))) and np.unique(arr).size > 2:
                hint = f"{raw}{'/s' if per_s else ''} given instead of {rad}?"
            elif float(np.max(np.abs(arr))) > 2.0 * math.degrees(spec.max_abs):
                hint = f"{raw}{'/s' if per_s else ''} or {deg} given instead of {rad}?"
            else:
                hint = f"{deg} given instead of {rad}?"
            bound = f"{spec.max_abs:g} {spec.unit}" if per_s else f"2*pi {spec.unit}"
            raise LogError(f"{src}: channel {name!r}{_where(log, name, i, j)} = {arr[i, j]:.6g}: "
                           f"|value| > {bound}, implausible ({hint})")
    quat = log.channels.get("base_quat")
    if quat is not None:
        norm = np.linalg.norm(quat, axis=1)
        bad = np.flatnonzero(np.abs(norm - 1.0) > QUAT_NORM_TOL)
        if bad.size:
            i = int(bad[0])
            raise LogError(f"{src}: channel 'base_quat'{_where(log, 'base_quat', i)} has norm {norm[i]:.6g}, "
                           f"differs from 1 by more than {QUAT_NORM_TOL:g} (expected a unit quaternion x, y, z, w)")
    contact = log.channels.get("contact")
    if contact is not None:
        bad2 = (contact != 0.0) & (contact != 1.0)
        if bad2.any():
            i, j = (int(k) for k in np.argwhere(bad2)[0])
            raise LogError(f"{src}: channel 'contact'{_where(log, 'contact', i, j)} = {contact[i, j]:.6g}, "
                           "expected 0 or 1")


def validate_log(log: Log, *, required: Iterable[str] | None = None, source: str = "") -> None:
    """Check ``log`` against the schema; raise :class:`LogError` (one line) at the first problem.

    Args:
        log: the log to check (not modified).
        required: channels the caller needs besides ``time`` (e.g. ``["q", "qd", "m_pos", "m_vel",
            "tau_cmd"]`` for the actuator-domain replay).
        source: name used at the start of every message (usually the file path); ``"log"`` if empty.
    """
    src = _src(source)
    if not isinstance(log, Log):
        raise LogError(f"{src}: expected a Log, got {type(log).__name__}")
    validate_meta(log.meta, source)
    _check_names(log, required, src)
    num_joints = len(log.meta["joint_names"])
    _check_shapes(log, num_joints, src)
    _check_finite(log, src)
    _check_time(log, src)
    _check_plausible(log, src)
