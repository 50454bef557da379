"""A log's joint columns are taken by name in the robot's order (any logger order, one-leg stands)."""

from __future__ import annotations

import numpy as np
import pytest

from legged_tendon.measurements import Log, LogError
from legged_tendon.measurements.joint_order import to_robot_order
from legged_tendon.sysid.data import ReplayConfig, prepare, robot_joint_names

ROBOT = ("l_a", "l_b", "r_a", "r_b")


def _log(names, extra_width=None) -> Log:
    T = 3
    D = len(names)
    q = np.arange(T * D, dtype=float).reshape(T, D)  # column k holds k, k + D, ...
    ch = {"time": np.arange(T) / 10.0, "q": q, "contact": np.zeros((T, 2)), "base_pos": np.ones((T, 3))}
    if extra_width:
        ch["x_gain"] = np.tile(np.arange(extra_width, dtype=float), (T, 1))
    return Log(ch, {"robot": "x", "rate_hz": 10.0, "joint_names": list(names)})


def test_columns_are_permuted_by_name_into_the_robot_order():
    lg = _log(["r_b", "l_a", "r_a", "l_b"], extra_width=4)
    out, note = to_robot_order(lg, ROBOT, 2)
    assert note is None and out.joint_names == list(ROBOT)
    # by hand: robot joint l_a was log column 1, l_b column 3, r_a column 2, r_b column 0
    assert out["q"][0].tolist() == [1.0, 3.0, 2.0, 0.0] and out["x_gain"][0].tolist() == [1.0, 3.0, 2.0, 0.0]
    assert np.array_equal(out["contact"], lg["contact"]) and np.array_equal(out["base_pos"], lg["base_pos"])
    assert lg.joint_names == ["r_b", "l_a", "r_a", "l_b"]  # the input is not modified


def test_robot_order_and_whole_legs_pass_through():
    lg = _log(ROBOT)
    assert to_robot_order(lg, ROBOT, 2)[0] is lg
    right = _log(["r_b", "r_a"])  # a one-leg stand, logged in another order
    out, _ = to_robot_order(right, ROBOT, 2)
    assert out.joint_names == ["r_a", "r_b"] and out["q"][0].tolist() == [1.0, 0.0]


def test_typos_partial_legs_and_foreign_names():
    with pytest.raises(LogError, match=r"run.csv: joint name\(s\) \['r_c'\] are not joints of the robot"):
        to_robot_order(_log(["l_a", "l_b", "r_a", "r_c"]), ROBOT, 2, "run.csv")
    with pytest.raises(LogError, match=r"joint\(s\) \['r_b'\] missing \(the replay needs whole legs of 2 joints\)"):
        to_robot_order(_log(["l_a", "l_b", "r_a"]), ROBOT, 2)
    with pytest.raises(LogError, match=r"the replay needs all 4 joints"):
        to_robot_order(_log(["l_a", "l_b"]), ROBOT, 4)
    foreign = _log(["j1", "j2", "j3", "j4"])
    out, note = to_robot_order(foreign, ROBOT, 2, "run.csv")
    assert out is foreign and "not the robot's" in note and "taken in the robot's order" in note
    with pytest.raises(LogError, match="not joints of the robot"):
        to_robot_order(foreign, ROBOT, 2, strict=True)


def test_columns_of_joints_the_robot_does_not_model_are_left_out():
    """A waist or arm joint logged beside whole legs: its columns are dropped with a note, the rest by name."""
    lg = _log(["waist", "r_b", "l_a", "arm", "r_a", "l_b"], extra_width=6)
    out, note = to_robot_order(lg, ROBOT, 2, "run.csv")
    assert out.joint_names == list(ROBOT) and "left out 2 joint column(s)" in note and "waist, arm" in note
    # by hand: l_a was log column 2, l_b 5, r_a 4, r_b 1
    assert out["q"][0].tolist() == [2.0, 5.0, 4.0, 1.0] and out["x_gain"][0].tolist() == [2.0, 5.0, 4.0, 1.0]
    one_leg, _ = to_robot_order(_log(["waist", "r_b", "r_a"]), ROBOT, 2)
    assert one_leg.joint_names == ["r_a", "r_b"] and one_leg["q"][0].tolist() == [2.0, 1.0]
    ns, note2 = to_robot_order(_log(["rb/waist", "rb/l_a", "rb/l_b"]), ROBOT, 2)
    assert ns.joint_names == ["l_a", "l_b"] and "ending" in note2 and "rb/waist" in note2
    with pytest.raises(LogError, match=r"\['waist'\] are not joints of the robot"):  # the robot's: no whole leg
        to_robot_order(_log(["waist", "l_a", "l_b", "r_a"]), ROBOT, 2)
    with pytest.raises(LogError, match="not joints of the robot"):
        to_robot_order(lg, ROBOT, 2, strict=True)


def test_a_namespace_in_front_of_the_names_is_matched_by_the_ending():
    lg = _log(["robot/r_b", "robot/l_a", "robot/r_a", "robot/l_b"])
    out, note = to_robot_order(lg, ROBOT, 2, "run.csv")
    assert out.joint_names == list(ROBOT) and "matched to the robot's by their ending" in note
    assert out["q"][0].tolist() == [1.0, 3.0, 2.0, 0.0]  # by hand, as in the unprefixed case
    same, note2 = to_robot_order(_log(["rp:l_a", "rp:l_b", "rp:r_a", "rp:r_b"]), ROBOT, 2)
    assert same["q"][0].tolist() == [0.0, 1.0, 2.0, 3.0] and note2 is not None
    for strict in (False, True):  # a typo behind the namespace is named, never taken by position
        with pytest.raises(LogError, match=r"\['robot/r_c'\] do not end in distinct joint names of the robot"):
            to_robot_order(_log(["robot/l_a", "robot/l_b", "robot/r_a", "robot/r_c"]), ROBOT, 2, strict=strict)
    with pytest.raises(LogError, match="do not end in distinct"):  # two columns for one joint
        to_robot_order(_log(["a/l_a", "b/l_a", "a/r_a", "a/r_b"]), ROBOT, 2)
    out3, note3 = to_robot_order(_log(["xl_a", "xl_b", "xr_a", "xr_b"]), ROBOT, 2)  # no separator: not a namespace
    assert "taken in the robot's order" in note3
    longer = ("l_a", "x_l_a")  # "ns/x_l_a" ends in both; the longer name is the joint
    out4, _ = to_robot_order(_log(["ns/x_l_a", "ns/l_a"]), longer, 2)
    assert out4["q"][0].tolist() == [1.0, 0.0]


def test_the_replay_of_a_reordered_log_is_the_replay_of_the_original(params):
    from conftest import ROBOT_TOML

    from legged_tendon.assets.robot_params import load_robot_params
    from legged_tendon.sysid.excitation import ExcitationConfig
    from legged_tendon.sysid.generate import GeneratorConfig, generate

    log = generate(params, load_robot_params(ROBOT_TOML), [],
                   GeneratorConfig(excitation=ExcitationConfig(duration=2.0, rate_hz=200.0), seed=1))
    names = robot_joint_names(params)
    assert tuple(log.joint_names) == names
    perm = [3, 0, 9, 1, 2, 4, 8, 5, 7, 6]
    shuffled = Log({k: (v[:, perm] if v.ndim == 2 and v.shape[1] == 10 else v) for k, v in log.channels.items()},
                   {**log.meta, "joint_names": [names[i] for i in perm]})
    a, b = prepare(log, params, ReplayConfig()), prepare(shuffled, params, ReplayConfig())
    assert b.log.joint_names == list(names)
    for c in a.measured:
        assert np.array_equal(a.measured[c], b.measured[c])
    assert np.array_equal(a.inputs.q, b.inputs.q) and np.array_equal(a.valid, b.valid)
