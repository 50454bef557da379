"""The generated robot in Newton on the CPU: mass, standing under the P-mode actuator-chain PD hold
for 2 s (base height within 5 cm, feet carrying m g), and falling without actuator torque."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

from legged_tendon.actuator.spec import ActuatorSpec, ChainUse
from legged_tendon.actuator.warp_chain import WarpChain
from legged_tendon.assets.mjcf_writer import standing_height
from legged_tendon.assets.robot_params import JOINT_NAMES, LEG_NAMES, load_robot_params, robot_dir

pytestmark = pytest.mark.slow

N_ENVS = 3
G = 9.81  # m/s^2
SIM_TIME = 2.0  # s
DT, SUBSTEPS = 0.02, 4


@pytest.fixture(scope="module")
def robot():
    return load_robot_params()


def make_worlds(robot, device):
    from legged_tendon.sim.world import RobotWorlds, SimSettings

    default_q = np.array([robot.default_angle(leg, j) for leg in LEG_NAMES for j in JOINT_NAMES])
    worlds = RobotWorlds(robot_dir() / f"{robot.name}.xml", N_ENVS, default_q, standing_height(robot) + 0.002,
                         SimSettings(control_dt=DT, substeps=SUBSTEPS), device=device)
    return worlds, default_q


def run(worlds, chain: WarpChain, seconds: float, device: str) -> tuple[np.ndarray, np.ndarray]:
    """Step with the chain before every substep; returns (base height per step (steps, N), last foot force)."""
    actions = wp.zeros((N_ENVS, worlds.dofs), dtype=float, device=device)
    heights = []

    def pre_substep() -> None:
        chain.step(worlds.q, worlds.qd, actions, worlds.joint_f)

    for _ in range(round(seconds / DT)):
        worlds.step(pre_substep)
        heights.append(worlds.joint_q.numpy()[:, 2].copy())
    return np.array(heights), worlds.foot_force.numpy().copy()


@pytest.fixture(scope="module")
def stand_result(robot, params, device):
    worlds, default_q = make_worlds(robot, device)
    use = ChainUse(control_type="P", default_q=tuple(default_q[:5]), kp=(500.0,) * 5, kd=(10.0,) * 5)
    chain = WarpChain(ActuatorSpec.build(params, use), N_ENVS, device, dt=DT / SUBSTEPS)
    h0 = worlds.joint_q.numpy()[:, 2].copy()
    heights, feet = run(worlds, chain, SIM_TIME, device)
    return worlds, h0, heights, feet, chain


def test_robot_mass(robot, stand_result):
    worlds = stand_result[0]
    assert worlds.robot_mass == pytest.approx(28.0, abs=1e-3)  # paper Sec. 2.1: ~28 kg
    assert worlds.robot_mass == pytest.approx(robot.total_mass, abs=1e-3)
    assert worlds.dofs == 10


def test_stands_under_chain_pd_hold(stand_result):
    worlds, h0, heights, feet, chain = stand_result
    assert heights.shape == (round(SIM_TIME / DT), N_ENVS)
    assert np.all(np.isfinite(heights))
    assert np.all(np.abs(heights - h0) < 0.05), f"base moved by {np.abs(heights - h0).max():.3f} m"
    # quasi-static at the end: the feet carry the whole weight
    total = feet.sum(axis=1)
    np.testing.assert_allclose(total, worlds.robot_mass * G, rtol=0.05)
    assert np.all(feet > 0.2 * worlds.robot_mass * G)  # on both feet
    # the chain, not the joints' passive damping, holds the robot: knee torques carry the crouch
    tau_j = chain.buffers["tau_j"].numpy()
    assert np.all(np.abs(tau_j[:, [3, 8]]) > 5.0)


def test_falls_without_actuator_torque(robot, params, device):
    """Zero-torque chain (T mode, zero actions): the crouched robot must collapse within 1 s."""
    worlds, _ = make_worlds(robot, device)
    chain = WarpChain(ActuatorSpec.build(params, ChainUse(control_type="T")), N_ENVS, device, dt=DT / SUBSTEPS)
    h0 = worlds.joint_q.numpy()[:, 2].copy()
    heights, _ = run(worlds, chain, 1.0, device)
    np.testing.assert_array_equal(chain.buffers["tau_j"].numpy(), 0.0)
    assert np.all(h0 - heights[-1] > 0.1), f"base dropped only {(h0 - heights[-1]).min():.3f} m"


@pytest.mark.parametrize("warn", [False, True])
def test_linesearch_print_is_off_unless_asked(robot, warn):
    """MuJoCo-Warp's in-kernel 'linesearch iterations limit reached' print is masked out by default (the
    overflow flag itself is still set per world); SimSettings(warn_linesearch=True) keeps it."""
    from mujoco_warp import OverflowType

    from legged_tendon.sim.world import RobotWorlds, SimSettings

    default_q = np.array([robot.default_angle(leg, j) for leg in LEG_NAMES for j in JOINT_NAMES])
    w = RobotWorlds(robot_dir() / f"{robot.name}.xml", 1, default_q, standing_height(robot) + 0.002,
                    SimSettings(control_dt=DT, substeps=SUBSTEPS, warn_linesearch=warn), device="cpu")
    mask = int(w.solver.mjw_model.opt.warn_overflow)
    assert bool(mask & int(OverflowType.LS_ITERATIONS)) is warn
    assert mask & int(OverflowType.NEFC)  # the other overflow warnings stay on
