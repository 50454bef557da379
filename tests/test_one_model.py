"""One actuator model for the simulator and the workbench.

An env built from an actuator file with ``[[effects]]`` (as the workbench exports one) simulates those
effects, and the workbench, replaying that env's rollout log with the same file's effects, predicts the
torques and encoder readings the env produced, sample for sample."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import ACTUATORS_TOML

from legged_tendon.actuator.spec import effects_from_params
from legged_tendon.assets.actuator_params import load_actuator_params
from legged_tendon.envs.registry import make_env
from legged_tendon.kernels.transmission_ref import joint_to_motor_pos
from legged_tendon.rl.play import eval_overrides
from legged_tendon.rl.rollout import record
from legged_tendon.studies.closed_loop import plant_log, replay_data
from legged_tendon.sysid.model import Model

EFFECTS = """
[[effects]]
name = "dead_zone"
joint = "left_knee_pitch"
delta = { value = 1.5, unit = "N*m", source = "test" }

[[effects]]
name = "coulomb_viscous"
joint = "right_hip_pitch"
F_c = { value = 2.0, unit = "N*m", source = "test" }
b = { value = 0.5, unit = "N*m*s/rad", source = "test" }

[[effects]]
name = "tendon_stiffness"
joint = "left_ankle_pitch"
s = { value = 0.7, unit = "1", source = "test" }

[[effects]]
name = "delay"
joint = "right_knee_pitch"
d = { value = 0.0125, unit = "s", source = "test" }

[[effects]]
name = "sensor_offset_scale"
joint = "left_hip_roll"
scale = { value = 0.05, unit = "1", source = "test" }
offset = { value = 1.0, unit = "N*m", source = "test" }

[[effects]]
name = "current_saturation"
joint = "right_ankle_pitch"
rho = { value = 0.5, unit = "1", source = "test" }

[[effects]]
name = "backlash"
joint = "right_knee_pitch"
b = { value = 0.04, unit = "rad", source = "test" }
"""


@pytest.fixture(scope="module")
def fitted_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("fitted") / "actuators_fitted.toml"
    p.write_text(ACTUATORS_TOML.read_text() + EFFECTS)
    return p


def _rollout(actuator_file, steps: int = 320, seed: int = 3):
    over = {**eval_overrides(2, nominal=True), "control.decimation": 1, "env.episode_length_s": 5.0}
    if actuator_file is not None:
        over["actuator.file"] = str(actuator_file)
    env, _ = make_env("biped_jump", over, device="cpu", seed=seed)
    g = torch.Generator().manual_seed(seed)
    freq = 1.0 + 4.0 * torch.rand(env.num_actions, generator=g)
    phase = 6.28 * torch.rand(env.num_actions, generator=g)
    t = [0]

    def policy(_obs):
        t[0] += 1
        return (0.25 * torch.sin(freq * t[0] * env.dt * 6.28 + phase)).expand(env.num_envs, -1)

    return env, record(env, policy, steps)


def test_env_simulates_the_files_effects(fitted_file):
    env, ro = _rollout(fitted_file)
    assert [(i.name, env.joint_names[i.joint]) for i in env.chain.spec.effects] == [
        ("dead_zone", "left_knee_pitch"), ("coulomb_viscous", "right_hip_pitch"), ("tendon_stiffness", "left_ankle_pitch"),
        ("delay", "right_knee_pitch"), ("sensor_offset_scale", "left_hip_roll"), ("current_saturation", "right_ankle_pitch"),
        ("backlash", "right_knee_pitch")]
    _, ro0 = _rollout(None)
    # the nominal file gives other torques from the first steps on (same seed, same policy)
    assert np.abs(ro.channels["tau_m"][:5] - ro0.channels["tau_m"][:5]).max() > 0.1


def test_workbench_predicts_what_the_env_simulated(fitted_file):
    env, ro = _rollout(fitted_file)
    assert ro.done[:, 0].sum() <= 1  # at most one reset (its samples are flagged and left out)
    nominal = load_actuator_params(ACTUATORS_TOML)
    fitted = load_actuator_params(fitted_file)
    names = list(env.joint_names)
    log = plant_log(ro, nominal, names, float(env.physics_dt), [0], robot=env.robot.name,
                    elastic=str(env.cfg.actuator.elastic), sensors=None)
    data = replay_data(log, nominal)
    model = Model(data, effects_from_params(fitted, names))
    pred = model.outputs()
    v = data.valid
    assert v.sum() > 250
    A = nominal.torque_map()
    enc = log["m_pos"] - joint_to_motor_pos(log["q"], A, 2)
    for ch, meas in (("tau_m", log["tau_m"]), ("tau_j", log["tau_j"]), ("enc_err", enc)):
        scale = float(np.abs(meas[v]).max())
        err = float(np.abs(pred[ch][v] - meas[v]).max())
        tol = 2e-6 if ch == "enc_err" else 2e-4 * scale
        assert err < tol, f"{ch}: workbench vs env max |diff| {err:.3g} (scale {scale:.3g})"
    # and the workbench without the effects does not (the comparison can fail)
    bare = Model(data, []).outputs()
    assert float(np.abs(bare["tau_j"][v] - log["tau_j"][v]).max()) > 0.5
