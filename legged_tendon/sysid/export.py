"""Write fitted parameters back into a copy of the robot's ``actuators.toml``, and DR ranges.

* Effects that *are* a nominal parameter are written into it: a coupling error fitted on the same
  row of both legs changes ``[coupling].J_m2j`` (the file has one block for both legs; the two legs'
  fits are averaged). Everything else goes into ``[[effects]]`` tables (name, joint, parameters), which
  ``load_actuator_params`` reads and ``actuator.spec.effects_from_params`` turns back into effect instances
  (the simulator runs them: ``train.py --actuators <file>``).
* Every written number keeps the ``{value, unit, source}`` form with
  ``source = "fitted: <report id>, 95% CI [lo, hi]"``.
* The copy is written next to the report; the source file is never modified unless the target is
  the source and ``overwrite_source=True``. The copy is re-read with the loader before returning.
* Domain-randomisation ranges: per fitted parameter ``value -+ widen * (CI half-width)``, clipped to
  the physical bounds (``widen = 2`` covers the estimation uncertainty with margin).
"""

from __future__ import annotations

import datetime as _dt
import json
import re
import tomllib
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import tomli_w

from legged_tendon.actuator.effects import EffectError, EffectInstance
from legged_tendon.actuator.effects.plugins import module_file
from legged_tendon.actuator.spec import effects_from_params
from legged_tendon.assets.actuator_params import ActuatorParams, load_actuator_params
from legged_tendon.sysid.refit import ParamEstimate

WORKBENCH_MARK = "# Effects added by the model-validation workbench"


class ExportError(ValueError):
    """The fitted parameters cannot be written (bad target, unreadable source, round-trip failure)."""


def report_id(now: _dt.datetime | None = None) -> str:
    """An id like ``workbench-20260115-143012``."""
    now = now or _dt.datetime.now()
    return now.strftime("workbench-%Y%m%d-%H%M%S")


def _toml_value(v) -> str:
    """A TOML literal for a number, string or (nested) list."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float, np.floating, np.integer)):
        f = float(v)
        if not np.isfinite(f):
            raise ExportError(f"export: cannot write the non-finite value {f}")
        return repr(f)
    if isinstance(v, str):
        return json.dumps(v)
    return "[" + ", ".join(_toml_value(x) for x in v) + "]"


def _inline(value, unit: str, source: str) -> str:
    """``{ value = ..., unit = "...", source = "..." }`` on one line."""
    return f"{{ value = {_toml_value(value)}, unit = {_toml_value(unit)}, source = {_toml_value(source)} }}"


def _replace_entry(text: str, section: str, key: str, line: str) -> str:
    lines = text.splitlines()
    in_sec = False
    for i, ln in enumerate(lines):
        s = ln.strip()
        if s.startswith("["):
            in_sec = s == f"[{section}]"
            continue
        if in_sec and re.match(rf"{re.escape(key)}\s*=", s):
            lines[i] = f"{key} = {line}"
            return "\n".join(lines) + "\n"
    raise ExportError(f"[{section}].{key} not found in the source file (expected one line 'key = {{...}}')")


def _strip_effects(text: str) -> str:
    """Remove earlier [[effects]] tables and the workbench comment (they are rewritten)."""
    out, skipping = [], False
    for ln in text.splitlines():
        s = ln.strip()
        if s.startswith(WORKBENCH_MARK):
            continue
        if s == "[[effects]]":
            skipping = True
            continue
        if skipping and s.startswith("[") and s != "[[effects]]":
            skipping = False
        if not skipping:
            out.append(ln)
    return "\n".join(out).rstrip() + "\n"


def _ci_text(est: ParamEstimate | None) -> str:
    return "" if est is None else f", 95% CI [{est.ci[0]:.6g}, {est.ci[1]:.6g}]"


def export_params(params: ActuatorParams, instances: Sequence[EffectInstance], estimates: Sequence[ParamEstimate],
                  joint_names: Sequence[str], target: str | Path, *, rid: str | None = None, overwrite: bool = False,
                  overwrite_source: bool = False) -> tuple[Path, ActuatorParams]:
    """Write the fitted model into a copy of the parameter file; returns (path, re-loaded params).

    Raises:
        ExportError: no source file, target exists (without ``overwrite``), target is the source
            (without ``overwrite_source``), or the written file does not load back.
    """
    if params.path is None or not Path(params.path).is_file():
        raise ExportError("export: the actuator parameters have no source file to copy")
    target = Path(target)
    src = Path(params.path)
    if target.resolve() == src.resolve() and not overwrite_source:
        raise ExportError(f"export: refusing to overwrite the source file {src} (write a copy, or pass "
                          "overwrite_source=True)")
    if target.exists() and not overwrite and target.resolve() != src.resolve():
        raise ExportError(f"export: {target} exists (pass overwrite=True to replace it)")
    rid = rid or report_id()
    by_name = {(e.label, e.param): e for e in estimates}
    names = list(joint_names)
    text = _strip_effects(src.read_text())
    M = params.joints_per_leg
    # coupling rows fitted on both legs -> J_m2j
    coupling: dict[int, list[EffectInstance]] = {}
    rest: list[EffectInstance] = []
    for inst in instances:
        if inst.name == "coupling_error":
            coupling.setdefault(inst.joint % M, []).append(inst)
        else:
            rest.append(inst)
    block = np.array(params.coupling_block, dtype=float)
    changed = False
    notes = []
    for r, insts in sorted(coupling.items()):
        legs = {inst.joint // M for inst in insts}
        if len(legs) < 2:
            rest.extend(insts)
            continue
        row = params.coupled_joints.index(r)
        block[row] += np.mean([inst.theta for inst in insts], axis=0)
        changed = True
        notes.append(f"row {names[r]} = mean of both legs' coupling_error fits")
    if changed:
        src_txt = f"fitted: {rid} ({'; '.join(notes)}); previous: {params.sources.get('coupling.J_m2j', '')}"
        text = _replace_entry(text, "coupling", "J_m2j", _inline(block.round(6).tolist(), "1", src_txt))
    modules = list(params.effect_modules) + [str(f) for inst in rest if (f := module_file(inst.effect)) is not None]
    text = _top_level(text, src, list(dict.fromkeys(modules)))
    if rest:
        text += f"\n{WORKBENCH_MARK} (legged_tendon.sysid), {rid}.\n"
        for inst in rest:
            label = inst.label(names)
            text += f"[[effects]]\nname = \"{inst.name}\"\njoint = \"{names[inst.joint]}\"\n"
            for p, v in zip(inst.effect.params, inst.theta):
                est = by_name.get((label, p.name))
                text += f"{p.name} = {_inline(float(v), p.unit, f'fitted: {rid}{_ci_text(est)}')}\n"
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_suffix(target.suffix + ".tmp")
    tmp.write_text(text)
    try:
        loaded = load_actuator_params(tmp)
        effects_from_params(loaded, names)
    except (ValueError, EffectError) as exc:
        tmp.unlink(missing_ok=True)
        raise ExportError(f"export: the written file does not load back ({exc})") from None
    tmp.replace(target)
    return target, load_actuator_params(target)


def _top_level(text: str, src: Path, modules: list[str]) -> str:
    """The copy's top-level keys made independent of where it is written: ``base`` as an absolute path, and
    ``effect_modules`` listing every user effect file the model needs (absolute paths)."""
    lines = text.splitlines(keepends=True)
    first_table = next((i for i, ln in enumerate(lines) if ln.lstrip().startswith("[")), len(lines))
    head, tail = lines[:first_table], lines[first_table:]
    out = []
    for ln in head:
        key = ln.split("=", 1)[0].strip() if "=" in ln and not ln.lstrip().startswith("#") else ""
        if key == "base":
            base = tomllib.loads(ln)["base"]
            out.append(f"base = {json.dumps(str((src.parent / base).resolve()))}\n")
        elif key != "effect_modules":
            out.append(ln)
    if modules:
        out.append("effect_modules = [" + ", ".join(json.dumps(m) for m in modules) + "]  # user effects\n")
    return "".join(out + tail)


def dr_ranges(estimates: Sequence[ParamEstimate], widen: float = 2.0) -> list[dict]:
    """Suggested domain-randomisation range per fitted parameter (see module doc)."""
    if not widen > 0:
        raise ValueError(f"widen: expected > 0, got {widen}")
    out = []
    for e in estimates:
        lo = e.value - widen * (e.value - e.ci[0])
        hi = e.value + widen * (e.ci[1] - e.value)
        out.append({"name": e.name, "effect": e.label, "param": e.param, "unit": e.unit, "value": e.value,
                    "low": max(lo, e.bounds[0]), "high": min(hi, e.bounds[1]), "ci": list(e.ci)})
    return out


def write_dr_ranges(ranges: list[dict], path: str | Path, rid: str) -> Path:
    """Write DR ranges as TOML ``[ranges."effect@joint.param"] = {value, low, high, unit}``."""
    doc = {"comment": f"domain-randomisation ranges suggested by {rid}: value -+ 2 x (95% CI half-width), "
                      "clipped to the physical bounds",
           "ranges": {r["name"]: {"value": r["value"], "low": r["low"], "high": r["high"], "unit": r["unit"]}
                      for r in ranges}}
    path = Path(path)
    path.write_text(tomli_w.dumps(doc))
    return path
