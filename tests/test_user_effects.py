"""User effects in one file: named by an actuator file's ``effect_modules`` (or $LEGGED_TENDON_EFFECTS), they
are imported wherever the file is used (spec, simulator, workbench) and the workbench's export writes the
line so the fitted file trains as is; ``base`` stays valid wherever the copy is written."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from legged_tendon import ROBOTS_DIR
from legged_tendon.actuator.effects import EffectError, effect_names, load_effect_modules
from legged_tendon.actuator.spec import ActuatorSpec
from legged_tendon.assets.actuator_params import ActuatorParamsError, load_actuator_params

DRIFT = Path(__file__).parent / "data" / "torque_drift.py"
ACT = ROBOTS_DIR / "tendon_biped" / "actuators.toml"


def _file(tmp_path: Path, modules: str, effect: bool = True) -> Path:
    text = (f'schema_version = 1\nbase = "{ACT}"\neffect_modules = {modules}\n'
            + ('[[effects]]\nname = "torque_drift"\njoint = "right_knee_pitch"\n'
               'rate = { value = 0.3, unit = "N*m/s", source = "test" }\n' if effect else ""))
    p = tmp_path / "sub" / "model.toml"
    p.parent.mkdir(exist_ok=True)
    p.write_text(text)
    return p


def test_actuator_file_imports_its_effect_module(tmp_path):
    (tmp_path / "sub").mkdir()
    rel = os.path.relpath(DRIFT, tmp_path / "sub")
    p = _file(tmp_path, f'["{rel}"]')                     # relative to the actuator file
    params = load_actuator_params(p)
    assert params.effect_modules == (str(DRIFT.resolve()),)
    spec = ActuatorSpec.build(params)
    assert [(i.name, spec.joint_names[i.joint]) for i in spec.effects] == [("torque_drift", "right_knee_pitch")]
    assert "torque_drift" in effect_names()
    assert load_effect_modules([DRIFT]) == load_effect_modules([DRIFT])   # imported once, not registered twice
    twin = tmp_path / "twin.py"
    twin.write_text(DRIFT.read_text())
    with pytest.raises(EffectError, match="twin.py: register_effect: an effect named 'torque_drift' is already"):
        load_effect_modules([twin])                          # another file defining the same name: refused


def test_bad_effect_modules_are_named(tmp_path):
    with pytest.raises(ActuatorParamsError, match="effect_modules"):
        load_actuator_params(_file(tmp_path, '"x.py"'))
    with pytest.raises(EffectError, match="no_such.py.*no such file"):
        ActuatorSpec.build(load_actuator_params(_file(tmp_path, '["no_such.py"]')))
    broken = tmp_path / "sub" / "broken.py"
    broken.write_text("raise RuntimeError('boom')\n")
    with pytest.raises(EffectError, match="broken.py: import failed .*boom"):
        ActuatorSpec.build(load_actuator_params(_file(tmp_path, '["broken.py"]', effect=False)))


def test_environment_variable_loads_effects_in_a_fresh_process():
    env = {**os.environ, "LEGGED_TENDON_EFFECTS": str(DRIFT)}
    code = "from legged_tendon.actuator.effects import effect_names; print('torque_drift' in effect_names())"
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=False, timeout=120)
    assert r.stdout.strip().endswith("True"), r.stderr[-2000:]


def test_export_writes_the_module_and_an_absolute_base(tmp_path, params):
    from legged_tendon.actuator.effects import EffectInstance, get_effect
    from legged_tendon.sysid.export import export_params

    load_effect_modules([DRIFT])
    plant = load_actuator_params(ROBOTS_DIR / "tendon_biped" / "plant_hidden_effects.toml")  # has base = "actuators.toml"
    names = ActuatorSpec.build(plant).joint_names
    inst = EffectInstance(get_effect("torque_drift"), names.index("right_knee_pitch"), np.array([0.25]))
    # the model to export: the file's own effects (the export rewrites them) plus the fitted user effect
    out, loaded = export_params(plant, [*ActuatorSpec.build(plant).effects, inst], [], names,
                                tmp_path / "elsewhere" / "fitted.toml")
    text = out.read_text()
    assert f'base = "{ACT.resolve()}"' in text
    assert str(DRIFT.resolve()) in text
    spec = ActuatorSpec.build(loaded)
    assert "torque_drift" in [i.name for i in spec.effects]
    assert len(spec.effects) == len(ActuatorSpec.build(plant).effects) + 1


def test_workbench_effects_option_registers_a_file_first(tmp_path):
    """``workbench.py --effects FILE``: an actuator file naming a user effect without ``effect_modules`` is read
    once the file is given; without it (a fresh process) the error names the unknown effect; a missing file is
    named. One subprocess: this test process may have registered torque_drift already."""
    model = _file(tmp_path, "[]")
    log = tmp_path / "short.npz"
    code = f"""
import contextlib, io
from legged_tendon.sysid.cli import main
assert main(["generate", "--duration", "2", "--rate", "200", "--out", {str(log)!r}]) == 0
base = ["compare", "--log", {str(log)!r}, "--params", {str(model)!r}]
err = io.StringIO()
with contextlib.redirect_stderr(err):
    rc_without = main(base)
    rc_missing = main(base[:1] + ["--effects", "no_such_effects.py"] + base[1:])
print("RESULT", rc_without, rc_missing, main(base[:1] + ["--effects", {str(DRIFT)!r}] + base[1:]))
print("STDERR", " | ".join(err.getvalue().splitlines()))
"""
    env = {k: v for k, v in os.environ.items() if k != "LEGGED_TENDON_EFFECTS"}
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=False, timeout=600)
    lines = {ln.split(" ", 1)[0]: ln.split(" ", 1)[1] for ln in r.stdout.splitlines() if ln.startswith(("RESULT", "STDERR"))}
    assert lines.get("RESULT") == "2 2 0", r.stdout[-3000:] + r.stderr[-3000:]
    assert "unknown effect 'torque_drift'" in lines["STDERR"]
    assert "no_such_effects.py" in lines["STDERR"] and "no such file" in lines["STDERR"]


def test_workbench_effects_lists_the_library_and_a_user_file(capsys):
    """``workbench.py effects``: one row per registered effect with its stages and parameter units; a user file
    given with --effects is listed; ``--effect NAME`` prints that effect's bounds; a typo is one line naming the
    closest name."""
    from legged_tendon.actuator.effects import get_effect
    from legged_tendon.sysid.cli import main

    assert main(["effects", "--effects", str(DRIFT)]) == 0
    rows = {ln.split()[0]: ln for ln in capsys.readouterr().out.splitlines()[1:-1]}
    assert set(rows) == set(effect_names()) and "torque_drift" in rows
    for name in ("cogging", "delay", "torque_drift"):
        eff = get_effect(name)
        assert rows[name].split()[1] == ",".join(eff.stages)
        assert all(f"{p.name} ({p.unit})" in rows[name] for p in eff.params)
    assert main(["effects", "--effect", "dead_zone"]) == 0
    out = capsys.readouterr().out
    p = get_effect("dead_zone").params[0]
    assert f"bounds [{p.lower:g}, {p.upper:g}]" in out and p.unit in out
    assert main(["effects", "--effect", "deadzone"]) == 2
    err = capsys.readouterr().err.strip()
    assert "unknown effect 'deadzone' (did you mean 'dead_zone'?" in err and len(err.splitlines()) == 1
