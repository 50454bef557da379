"""actuators.toml: the committed file loads with the expected values; malformed or implausible files
(written to tmp_path from a copy of the committed one) are rejected with a one-line ActuatorParamsError."""

from __future__ import annotations

import copy
import dataclasses
import tomllib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from conftest import ACTUATORS_TOML

from legged_tendon.assets.actuator_params import ActuatorParamsError, load_actuator_params

PAPER_PRINTED_J = [[1.0, 0.0, 0.0], [0.384, 0.5, 0.5], [0.0, 0.74, 0.74]]


@pytest.fixture(scope="module")
def doc() -> dict:
    with ACTUATORS_TOML.open("rb") as f:
        return tomllib.load(f)


def write_variant(doc: dict, tmp_path: Path, change: Callable[[dict], None]) -> Path:
    d = copy.deepcopy(doc)
    change(d)
    path = tmp_path / "actuators.toml"
    path.write_bytes(tomli_w.dumps(d).encode())
    return path


def setv(section: str, key: str, value) -> Callable[[dict], None]:
    def change(d: dict) -> None:
        d[section][key]["value"] = value
    return change


def delete(section: str, key: str | None = None) -> Callable[[dict], None]:
    def change(d: dict) -> None:
        if key is None:
            del d[section]
        else:
            del d[section][key]
    return change


# ---------------------------------------------------------------------------------------- committed file
def test_committed_file_values(params):
    """Paper values (Sec. 2.2-2.4) and the restored-sign coupling block, checked by hand."""
    np.testing.assert_array_equal(params.k, [1.0, 1.0, 1.0, 3.0, 2.0])
    assert params.K == 6.5e5  # 650 N/mm in N/m
    assert params.lambda_range == (0.05, 0.1)
    np.testing.assert_array_equal(params.lam, [0.0, 0.0, 0.0, 0.075, 0.075])
    assert params.epsilon == 0.05 and params.soft_factor == 0.95
    np.testing.assert_array_equal(params.coupling_block, [[1.0, 0.0, 0.0], [0.384, 0.5, 0.5], [0.0, 0.74, -0.74]])
    assert params.coupled_joints == (0, 3, 4)
    assert np.isclose(np.linalg.det(params.coupling_block), -0.74)
    # 2-norm condition number 1.76 (the loader's check); the file's "cond ~ 3.4" is the Frobenius one
    np.testing.assert_allclose(np.linalg.cond(params.coupling_block), 1.7625, rtol=1e-4)
    np.testing.assert_allclose(np.linalg.cond(params.coupling_block, "fro"), 3.3972, rtol=1e-4)
    want_A = np.eye(5)
    want_A[3] = [3 * 0.384, 0, 0, 1.5, 1.5]
    want_A[4] = [0, 0, 0, 1.48, -1.48]
    np.testing.assert_allclose(params.torque_map(), want_A, rtol=1e-12)
    np.testing.assert_array_equal(params.r_m, [0, 0, 0, 0.015, 0.015])
    # P_limit = peak * no-load speed / 4 (the file says "derived")
    np.testing.assert_allclose(params.power_limit, params.peak_torque * params.max_speed / 4)
    assert params.bound_mode == "paper" and params.box_mapping == "abs" and params.delta_sign == "abs"


def test_provenance_kept(params, doc):
    expected = {f"{s}.{k}" for s, sec in doc.items() if isinstance(sec, dict) for k in sec}
    assert set(params.sources) == expected
    assert params.sources["error_model.K"].startswith("paper")
    assert params.sources["motors.peak_torque"].startswith("assumption")
    assert params.path == ACTUATORS_TOML


def test_frozen_and_read_only(params):
    with pytest.raises(dataclasses.FrozenInstanceError):
        params.K = 1.0
    with pytest.raises(ValueError):
        params.k[0] = 2.0  # arrays are read-only views
    changed = params.replace(lam=np.array([0.0, 0.0, 0.0, 0.05, 0.1]))
    np.testing.assert_array_equal(changed.lam, [0.0, 0.0, 0.0, 0.05, 0.1])
    np.testing.assert_array_equal(params.lam, [0.0, 0.0, 0.0, 0.075, 0.075])  # original untouched
    with pytest.raises(ActuatorParamsError, match="outside lambda_range"):
        params.replace(lam=np.array([0.0, 0.0, 0.0, 0.2, 0.075]))


@pytest.mark.parametrize("lam", [[0.0, 0.0, 0.0, 0.05, 0.1], [0.0, 0.0, 0.0, 0.1, 0.05]])
def test_lambda_at_its_bounds_loads(doc, tmp_path, lam):
    p = load_actuator_params(write_variant(doc, tmp_path, setv("error_model", "lambda", lam)))
    np.testing.assert_array_equal(p.lam, lam)


def test_unchanged_round_trip_loads(doc, tmp_path):
    """The writer used by the bad-file tests itself produces a loadable file (so they test the change)."""
    p = load_actuator_params(write_variant(doc, tmp_path, lambda d: None))
    np.testing.assert_array_equal(p.torque_map(), load_actuator_params(ACTUATORS_TOML).torque_map())


# ---------------------------------------------------------------------------------------- bad files
def _extra_top(d: dict) -> None:
    d["gearbox"] = {"ratio": {"value": 3, "unit": "1", "source": "x"}}


def _extra_key(d: dict) -> None:
    d["error_model"]["damping"] = {"value": 1.0, "unit": "N*m*s/rad", "source": "x"}


def _extra_field(d: dict) -> None:
    d["error_model"]["K"]["tolerance"] = 0.1


def _bare_number(d: dict) -> None:
    d["error_model"]["K"] = 6.5e5


BAD = [
    ("unknown section", _extra_top, "unknown section or key 'gearbox'"),
    ("unknown key", _extra_key, r"unknown key \[error_model\].damping"),
    ("unknown entry field", _extra_field, r"\[error_model\].K has unknown fields \['tolerance'\]"),
    ("value without unit/source table", _bare_number, r"\[error_model\].K must be a table"),
    ("missing section", delete("motors"), r"missing section \[motors\]"),
    ("missing key", delete("bound", "epsilon"), r"missing key \[bound\].epsilon"),
    ("K in N/mm", setv("error_model", "K", 650.0), "N/mm given instead of N/m"),
    ("r_m in mm", setv("error_model", "r_m", [0.0, 0.0, 0.0, 15.0, 15.0]), "mm given instead of m"),
    ("lambda above range", setv("error_model", "lambda", [0.0, 0.0, 0.0, 0.12, 0.075]), "outside lambda_range"),
    ("lambda below range", setv("error_model", "lambda", [0.0, 0.0, 0.0, 0.075, 0.04]), "outside lambda_range"),
    ("singular J (as printed)", setv("coupling", "J_m2j", PAPER_PRINTED_J), "singular or ill-conditioned"),
    ("J wrong size", setv("coupling", "J_m2j", [[1.0, 0.0], [0.0, 1.0]]), "must be 3x3"),
    ("max speed in rpm", setv("motors", "max_speed", [3000.0] * 5), "rpm or deg/s"),
    ("negative peak torque", setv("motors", "peak_torque", [150.0, -1.0, 50.0, 60.0, 50.0]), "must be > 0"),
    ("wrong type", setv("error_model", "K", "stiff"), "wrong type"),
    ("wrong length", setv("error_model", "lambda_range", [0.05]), "must have 2 entries"),
    ("per-joint length", setv("motors", "power_limit", [750.0] * 4), "power_limit must have 5 entries"),
    ("unknown bound mode", setv("bound", "mode", "isaac"), "bound.mode must be one of"),
    ("unknown box mapping", setv("bound", "box_mapping", "min"), "bound.box_mapping must be one of"),
    ("soft factor > 1", setv("bound", "soft_factor", 1.5), "soft_factor must be in"),
    ("k disagrees with pulleys", setv("ratios", "k", [1.0, 1.0, 1.0, 4.0, 2.0]), "disagrees with the knee pulley"),
    ("cascade on a direct joint", setv("error_model", "upstream", [-1, -1, -1, -1, 2]), "must name a single-stage"),
    ("schema version", lambda d: d.update(schema_version=2), "schema_version 2 is not supported"),
]


@pytest.mark.parametrize("change, message", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_file_rejected_with_one_line_error(doc, tmp_path, change, message):
    path = write_variant(doc, tmp_path, change)
    with pytest.raises(ActuatorParamsError, match=message) as info:
        load_actuator_params(path)
    text = str(info.value)
    assert "\n" not in text and text.startswith(str(path))
    assert isinstance(info.value, ValueError)


def test_unreadable_files(tmp_path):
    with pytest.raises(ActuatorParamsError, match="file not found"):
        load_actuator_params(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[error_model\nK = 1")
    with pytest.raises(ActuatorParamsError, match="not valid TOML") as info:
        load_actuator_params(bad)
    assert "\n" not in str(info.value)

