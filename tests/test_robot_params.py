"""robot.toml: the committed file loads (28 kg, paper Sec. 2.1), bad files are rejected with a one-line
RobotParamsError, and the committed MJCF is what the generator produces from it."""

from __future__ import annotations

import copy
import shutil
import tomllib
from collections.abc import Callable
from pathlib import Path

import pytest
import tomli_w
from conftest import ROBOT_TOML

from legged_tendon.assets import generate
from legged_tendon.assets.mjcf_writer import joint_names, standing_height
from legged_tendon.assets.robot_params import JOINT_NAMES, RobotParamsError, load_robot_params


@pytest.fixture(scope="module")
def doc() -> dict:
    return tomllib.loads(ROBOT_TOML.read_text())


@pytest.fixture(scope="module")
def robot():
    return load_robot_params()


def write_variant(doc: dict, tmp_path: Path, change: Callable[[dict], None]) -> Path:
    d = copy.deepcopy(doc)
    change(d)
    path = tmp_path / "robot.toml"
    path.write_text(tomli_w.dumps(d))
    return path


def setv(section: str, key: str, value) -> Callable[[dict], None]:
    def change(d: dict) -> None:
        d[section][key] = value
    return change


# ---------------------------------------------------------------------------------------- committed file
def test_committed_robot(robot):
    assert robot.path == ROBOT_TOML and robot.name == "tendon_biped"
    # 15 + 3 + 2 * 1.5 (trunk, head, arms) + 2 * (0.35 + 0.35 + 1.6 + 0.8 + 0.4) = 28 kg (paper: ~28 kg)
    assert robot.total_mass == pytest.approx(28.0, abs=1e-9)
    lg = robot.leg
    leg_mass = lg["hip_link_mass"] + lg["hip_roll_link_mass"] + lg["thigh_mass"] + lg["shank_mass"] + lg["foot_mass"]
    assert leg_mass < 3.6  # paper Sec. 2.1: a single leg weighs below 3.6 kg
    assert joint_names()[:5] == [f"left_{j}" for j in JOINT_NAMES] and len(joint_names()) == 10


def test_mirroring(robot):
    assert robot.joint_range("left", "hip_roll") == (-0.35, 0.45)
    assert robot.joint_range("right", "hip_roll") == (-0.45, 0.35)
    assert robot.joint_range("right", "knee_pitch") == robot.joint_range("left", "knee_pitch") == (0.0, 2.3)
    assert robot.default_angle("right", "hip_pitch") == robot.default_angle("left", "hip_pitch") == -0.4
    for leg in ("left", "right"):
        for j in JOINT_NAMES:
            lo, hi = robot.joint_range(leg, j)
            assert lo <= robot.default_angle(leg, j) <= hi


def test_standing_height_by_hand(robot):
    """0.08 (hip below base) + 2 * 0.38 cos(0.4) (thigh and shank at +-0.4 rad) + 0.05 (ankle above sole)."""
    import math

    assert standing_height(robot) == pytest.approx(0.08 + 0.76 * math.cos(0.4) + 0.05, abs=1e-12)


# ---------------------------------------------------------------------------------------- bad files
def _unknown_section(d: dict) -> None:
    d["arms"] = {"mass": 1.0}


def _unknown_key(d: dict) -> None:
    d["leg"]["toe_length"] = 0.05


BAD = [
    ("unknown section", _unknown_section, "unknown section 'arms'"),
    ("unknown key", _unknown_key, r"unknown keys in \[leg\]: \['toe_length'\]"),
    ("missing section", lambda d: d.pop("contact"), r"missing section \[contact\]"),
    ("missing key", lambda d: d["leg"].pop("thigh_length"), r"missing keys in \[leg\]: \['thigh_length'\]"),
    ("range reversed", setv("joints", "knee_pitch", [2.3, 0.0]), "lower < upper"),
    ("range in degrees", setv("joints", "knee_pitch", [0.0, 130.0]), "degrees given instead of rad"),
    ("default outside range", setv("default_pose", "knee_pitch", -0.2), "outside its range"),
    ("negative mass", setv("leg", "thigh_mass", -1.6), r"leg.thigh_mass must be > 0"),
    ("zero size", setv("torso", "size", [0.22, 0.0, 0.5]), r"torso.size must be > 0"),
]


@pytest.mark.parametrize("change, message", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_file_rejected(doc, tmp_path, change, message):
    path = write_variant(doc, tmp_path, change)
    with pytest.raises(RobotParamsError, match=message) as info:
        load_robot_params(path)
    assert "\n" not in str(info.value) and str(info.value).startswith(str(path))
    assert isinstance(info.value, ValueError)


def test_unchanged_round_trip_loads(doc, tmp_path):
    assert load_robot_params(write_variant(doc, tmp_path, lambda d: None)).total_mass == pytest.approx(28.0)


def test_unreadable_files(tmp_path):
    with pytest.raises(RobotParamsError, match="file not found"):
        load_robot_params(tmp_path / "nope.toml")
    bad = tmp_path / "robot.toml"
    bad.write_text("[leg\n")
    with pytest.raises(RobotParamsError, match="not valid TOML"):
        load_robot_params(bad)


# ---------------------------------------------------------------------------------------- generator
def test_committed_mjcf_up_to_date(capsys):
    assert generate.main(["--check"]) == 0
    assert "up to date" in capsys.readouterr().out


def test_check_detects_stale_mjcf(tmp_path, monkeypatch, capsys):
    """--check fails on a changed robot.toml until the assets are regenerated (in a copy under tmp_path)."""
    folder = tmp_path / "tendon_biped"
    shutil.copytree(ROBOT_TOML.parent, folder)  # robot.toml and every committed generated file
    monkeypatch.setattr(generate, "robot_dir", lambda name: tmp_path / name)
    assert generate.main(["--check"]) == 0
    text = (folder / "robot.toml").read_text().replace("thigh_length = 0.38", "thigh_length = 0.40")
    (folder / "robot.toml").write_text(text)
    assert generate.main(["--check"]) == 1
    assert "OUT OF DATE" in capsys.readouterr().out
    assert generate.main([]) == 0
    assert generate.main(["--check"]) == 0
    assert 'pos="0 0 -0.4"' in (folder / "tendon_biped.xml").read_text()  # the new thigh length
