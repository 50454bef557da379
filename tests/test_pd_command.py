"""A position-controlled robot's log: tau_cmd computed from the targets and the driver's PD gains in the metadata.

The targets are built here from a generated log's tau_cmd by inverting the PD law by hand, so the computed
command must give the logged one back (and the replay the same fit).
"""

from __future__ import annotations

import numpy as np
import pytest

from legged_tendon.assets.robot_params import load_robot_params
from legged_tendon.measurements import Log, LogError, write_log
from legged_tendon.measurements.joint_order import permute_joints
from legged_tendon.sysid.compare import compare
from legged_tendon.sysid.data import prepare
from legged_tendon.sysid.excitation import ExcitationConfig
from legged_tendon.sysid.generate import GeneratorConfig, generate
from legged_tendon.sysid.replay import ActuatorBackend
from legged_tendon.sysid.report import read_replay_log

KP = np.array([40.0, 30.0, 20.0, 60.0, 25.0, 41.0, 31.0, 21.0, 61.0, 26.0])  # N*m/rad, per joint
KD = 1.5  # N*m*s/rad, every joint


@pytest.fixture(scope="module")
def log(params):
    return generate(params, load_robot_params(), [], GeneratorConfig(excitation=ExcitationConfig(duration=4.0), seed=3))


def _legs(params) -> np.ndarray:
    A = np.asarray(params.torque_map(), dtype=float)
    return A if A.ndim == 3 else np.stack([A, A])


def _position_log(log: Log, params, space: str) -> Log:
    """tau_cmd removed; the target that the PD law turns back into it, and the controller in the metadata."""
    tau = log["tau_cmd"]
    if space == "motor":
        target = {"m_target": log["m_pos"] + (tau + KD * log["m_vel"]) / KP}
    else:
        A, M = _legs(params), params.joints_per_leg
        tau_j = np.concatenate([tau[:, l * M:(l + 1) * M] @ A[l].T for l in range(2)], axis=1)  # tau_j = A tau_m
        target = {"q_target": log["q"] + (tau_j + KD * log["qd"]) / KP}
    chans = {k: v for k, v in log.channels.items() if k != "tau_cmd"} | target
    return Log(chans, dict(log.meta, controller={"type": "pd", "space": space, "kp": KP.tolist(), "kd": KD}))


@pytest.mark.parametrize("space", ["motor", "joint"])
def test_the_pd_law_gives_the_logged_command_back(params, log, space):
    d = prepare(_position_log(log, params, space), params, source="run.csv")
    ref = prepare(log, params)
    np.testing.assert_allclose(d.inputs.tau_cmd, ref.inputs.tau_cmd, atol=1e-9)
    assert any(f"computed from the {space}-space PD" in w for w in d.warnings)


def test_gains_follow_the_columns_when_the_logger_orders_them_otherwise(params, log):
    """Columns written right leg first: the per-joint kp is in that order too, and the command is still right."""
    pos = _position_log(log, params, "motor")
    perm = list(range(5, 10)) + list(range(5))
    shuffled = permute_joints(pos, perm, [log.joint_names[k] for k in perm])
    shuffled = Log(dict(shuffled.channels), dict(shuffled.meta, controller=dict(
        pos.meta["controller"], kp=KP[perm].tolist())))
    d = prepare(shuffled, params)
    np.testing.assert_allclose(d.inputs.tau_cmd, prepare(log, params).inputs.tau_cmd, atol=1e-9)


def test_a_position_log_fits_like_the_torque_log(params, log, tmp_path):
    p = write_log(_position_log(log, params, "motor"), tmp_path / "pos.csv")
    backend = ActuatorBackend(params, ())
    a, b = compare(log, backend), compare(read_replay_log(p), backend)
    for ch in ("tau_m", "tau_j"):
        assert abs(a.fit(ch) - b.fit(ch)) < 1e-6


@pytest.mark.parametrize("ctl, msg", [
    ({"space": "motor", "kp": 1.0}, r"controller.kd is missing"),
    ({"space": "wrist", "kp": 1.0, "kd": 0.0}, r"controller.space: expected 'motor' or 'joint'"),
    ({"space": "motor", "kp": [1.0, 2.0], "kd": 0.0}, r"controller.kp: expected one number or 10"),
    ({"space": "motor", "kp": -1.0, "kd": 0.0}, r"controller.kp: gains must be finite and >= 0"),
    ({"space": "motor", "kp": "stiff", "kd": 0.0}, r"controller.kp: expected a number or a list"),
    ({"space": "motor", "kp": 1.0, "kd": 0.0, "ki": 2.0}, r"unknown key\(s\) \['ki'\]"),
    ({"type": "pid", "space": "motor", "kp": 1.0, "kd": 0.0}, r"controller.type: only 'pd'"),
    ({"space": "joint", "kp": 1.0, "kd": 0.0}, r"joint-space PD needs the target channel 'q_target'"),
])
def test_bad_controller_metadata_is_one_line(params, log, ctl, msg):
    pos = _position_log(log, params, "motor")
    with pytest.raises(LogError, match=msg) as exc:
        prepare(Log(dict(pos.channels), dict(pos.meta, controller=ctl)), params, source="run.csv")
    assert "\n" not in str(exc.value) and str(exc.value).startswith("run.csv: metadata controller")


def test_a_log_with_tau_cmd_is_never_recomputed(params, log):
    """A controller entry beside a logged tau_cmd changes nothing (the logged command is what the motor got)."""
    both = Log(dict(log.channels) | {"m_target": log["m_pos"]},
               dict(log.meta, controller={"space": "motor", "kp": 1000.0, "kd": 0.0}))
    d = prepare(both, params)
    np.testing.assert_array_equal(d.inputs.tau_cmd, prepare(log, params).inputs.tau_cmd)
    assert not any("PD" in w for w in d.warnings)
