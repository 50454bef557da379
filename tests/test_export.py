"""The exported ONNX policy: one self-contained file, the same actions as TorchScript, and the metadata
a deployment stack reads (joint order, default pose, action scale, gains, control period, observation
layout), checked against the env's own numbers."""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    from legged_tendon.envs.base.legged_robot_config import runner_dict
    from legged_tendon.envs.registry import make_env, make_train_cfg
    from legged_tendon.rl.export import export_policy, policy_metadata
    from legged_tendon.rl.runner import Runner

    env, _ = make_env("biped_jump", {"env.num_envs": 2}, device="cpu", seed=0)
    runner = Runner(env, runner_dict(make_train_cfg("biped_jump")), log_dir=None, device="cpu")
    out = tmp_path_factory.mktemp("export")
    paths = export_policy(runner, out, policy_metadata(env))
    return env, paths, out


def test_onnx_is_one_file_and_matches_torchscript(exported):
    from legged_tendon.rl.export import check_onnx

    env, paths, out = exported
    assert sorted(p.name for p in out.iterdir()) == ["policy.onnx", "policy.pt"]
    obs_dim = int(env.get_observations()["policy"].shape[1])
    assert check_onnx(paths["onnx"], paths["jit"], obs_dim) < 1e-5


def test_onnx_metadata_round_trip(exported):
    from legged_tendon.rl.export import read_onnx_metadata

    env, paths, _ = exported
    md = read_onnx_metadata(paths["onnx"])
    assert md["joint_names"] == list(env.joint_names) and len(md["joint_names"]) == 10
    assert md["control_dt"] == pytest.approx(0.02) and md["physics_dt"] == pytest.approx(0.005)
    cfg = env.cfg
    np.testing.assert_allclose(md["default_joint_pos"], env.setup.spec.q_default)
    assert md["control_type"] == cfg.control.control_type
    # the config's per-joint gains, by joint name (the file stores them in the policy's joint order)
    for name, kp in zip(md["joint_names"], md["kp"]):
        joint = name.split("_", 1)[1]
        assert kp == pytest.approx(cfg.control.stiffness[joint]), name
    assert md["observation_terms"] == list(cfg.observations.policy)
    assert sum(md["observation_widths"]) == int(env.get_observations()["policy"].shape[1])
    assert md["observation_clip"] == pytest.approx(cfg.observations.clip)
