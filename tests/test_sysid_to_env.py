"""Simulator plant = workbench effects, and the mapping between them.

* The plant kernel against its NumPy reference (per-env gain, per-joint parameters, the chain's
  previous-torque state), and that reference against the workbench's chain with ``dead_zone`` and
  ``coulomb_viscous`` (the one-definition check).
* ``sysid.to_env``: fitted effects / exported ``[[effects]]`` -> ``plant.*`` overrides and back.
* A scripted (non-learned) rollout of the biped on a plant with per-joint effects: the rollout log
  in the controller's view is replayed *exactly* by the workbench's chain with the plant's effects,
  and the workbench identifies the plant from the noisy log (tolerances in
  ``test_identification_recovers_the_plant``).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
import warp as wp

from legged_tendon.kernels import transmission_ref as tr
from legged_tendon.kernels.chain import ActuatorChain, ChainConfig
from legged_tendon.kernels.plant_effects import PlantEffects
from legged_tendon.kernels.plant_effects_ref import SIGN_VELOCITY, plant_torque
from legged_tendon.measurements import BIPED_JOINT_NAMES
from legged_tendon.sysid.bound import controller_bound
from legged_tendon.sysid.chain import ChainInputs, run_chain
from legged_tendon.actuator.effects import EffectInstance, get_effect
from legged_tendon.actuator.effects.base import SIGN_VELOCITY as LIBRARY_SIGN_VELOCITY
from legged_tendon.sysid.export import export_params
from legged_tendon.sysid.to_env import fitted_to_overrides, plant_to_effects

NAMES = list(BIPED_JOINT_NAMES)
D = 10
DT = 0.02  # policy period of biped_jump, s


def test_one_smoothing_width():
    assert LIBRARY_SIGN_VELOCITY is SIGN_VELOCITY


# ---------------------------------------------------------------------------------------- kernel vs ref
@pytest.mark.parametrize("apply_err", [True, False])
def test_plant_kernel_matches_reference(device, params, apply_err):
    n = 64
    rng = np.random.default_rng(4)
    chain = ActuatorChain(params, ChainConfig(apply_motor_error=apply_err), n, 2, device)
    lam = rng.uniform(0.0, 0.12, (n, D))
    strength = rng.uniform(0.85, 1.15, (n, D))
    chain.set_env_params(lam=lam, strength=strength)
    dead, coul, visc = rng.uniform(0.5, 2.0, D), rng.uniform(0.5, 3.0, D), rng.uniform(0.0, 0.6, D)
    plant = PlantEffects(chain, dead, coul, visc)
    tau_m = rng.uniform(-40, 40, (n, D)).astype(np.float32)
    tau_m[:, 0] = rng.uniform(-1.0, 1.0, n)  # inside the (scaled) band: must become exactly 0
    qd = (rng.standard_normal((n, D)) * rng.choice([0.01, 0.1, 3.0], (n, D))).astype(np.float32)
    tm_wp = wp.array(tau_m, dtype=float, device=device)
    tj_wp = wp.zeros((n, D), dtype=float, device=device)
    jf_wp = wp.zeros((n, D), dtype=float, device=device)
    plant.step(tm_wp, wp.array(qd, dtype=float, device=device), tj_wp, jf_wp)
    lam32, s32 = chain.lam.numpy().astype(np.float64), chain.strength.numpy().astype(np.float64)
    gain = s32 * (1.0 - lam32) if apply_err else s32
    tm_ref, tj_ref = plant_torque(tau_m.astype(np.float64), qd.astype(np.float64), params.torque_map(), dead, coul,
                                  visc, 2, gain=gain)
    np.testing.assert_allclose(tm_wp.numpy(), tm_ref, rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(chain.tau_prev.numpy(), tm_ref, rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(tj_wp.numpy(), tj_ref, rtol=1e-5, atol=1e-3)
    np.testing.assert_array_equal(jf_wp.numpy(), tj_wp.numpy())
    small = np.abs(tau_m[:, 0]) <= 0.99 * dead[0] * gain[:, 0]
    assert small.any() and np.all(tm_wp.numpy()[small, 0] == 0.0)
    # the dead zone written out for one element: band scaled by the gain
    t, g, d = float(tau_m[3, 2]), float(gain[3, 2]), float(dead[2])
    assert tm_wp.numpy()[3, 2] == pytest.approx(np.sign(t) * max(abs(t) - g * d, 0.0), rel=1e-5, abs=1e-4)


def test_plant_with_zero_parameters_is_the_chain(device, params):
    n = 8
    rng = np.random.default_rng(5)
    chain = ActuatorChain(params, ChainConfig(), n, 2, device)
    plant = PlantEffects(chain, 0.0, 0.0, 0.0)
    tau_m = rng.uniform(-40, 40, (n, D)).astype(np.float32)
    tm, tj, jf = (wp.array(tau_m, dtype=float, device=device), wp.zeros((n, D), dtype=float, device=device),
                  wp.zeros((n, D), dtype=float, device=device))
    plant.step(tm, wp.array(rng.standard_normal((n, D)).astype(np.float32), dtype=float, device=device), tj, jf)
    np.testing.assert_array_equal(tm.numpy(), tau_m)
    np.testing.assert_allclose(tj.numpy(), tr.motor_to_joint_torque(tau_m.astype(np.float64), params.torque_map(), 2),
                               rtol=1e-5, atol=1e-4)


@pytest.mark.parametrize("bad", [-0.1, [1.0] * 9, float("nan"), "x"])
def test_plant_rejects_bad_parameters(device, params, bad):
    chain = ActuatorChain(params, ChainConfig(), 2, 2, device)
    with pytest.raises(ValueError, match="plant.coulomb"):
        PlantEffects(chain, 0.0, bad, 0.0)


def test_plant_reference_equals_library_effects(params):
    """The plant's equations (reference) and the workbench's chain with dead_zone + coulomb_viscous on
    every column give the same motor and joint torques, clipping included."""
    rng = np.random.default_rng(6)
    T = 400
    t = np.arange(T) * 0.002
    q = 0.5 * np.sin(2 * np.pi * (4.0 + 0.3 * np.arange(D)) * t[:, None] + rng.uniform(0, 6, D))
    qd = np.gradient(q, 0.002, axis=0)
    peak = np.tile(params.peak_torque, 2)
    tau_cmd = peak * 0.8 * np.sin(2 * np.pi * 2.3 * t[:, None] + rng.uniform(0, 6, D))
    m_pos = tr.joint_to_motor_pos(q, params.torque_map(), 2)
    bound = controller_bound(params, q, qd, m_pos, np.zeros((T, D)))["tau_m_bound"]
    assert (np.abs(tau_cmd) > bound).mean() > 0.05, "inputs must clip"
    inp = ChainInputs.build(params, tau_cmd=tau_cmd, bound=bound, q=q, qd=qd, dt=0.002, joint_names=NAMES)
    dead, coul, visc = rng.uniform(0.5, 2.0, D), rng.uniform(0.5, 3.0, D), rng.uniform(0.1, 0.6, D)
    insts = [EffectInstance(get_effect("dead_zone"), j, [dead[j]]) for j in range(D)]
    insts += [EffectInstance(get_effect("coulomb_viscous"), j, [coul[j], visc[j]]) for j in range(D)]
    sig, _ = run_chain(inp, insts)
    gain = 1.0 - np.tile(params.lam, 2)  # the chain's applied torque: clip(u) (1 - lambda), strength 1
    tau_m_chain = np.clip(tau_cmd, -bound, bound) * gain
    tm, tj = plant_torque(tau_m_chain, qd, params.torque_map(), dead, coul, visc, 2, gain=gain)
    np.testing.assert_allclose(sig.tau_m[0], tm, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(sig.tau_j_meas[0], tj, rtol=1e-12, atol=1e-10)
    assert np.abs(tm - tau_m_chain).max() > 0.5  # the dead zone acts


# ---------------------------------------------------------------------------------------- mapping
def _inst(name, joint, theta):
    return EffectInstance(get_effect(name), NAMES.index(joint), np.asarray(theta, float))


def test_fitted_effects_map_to_per_joint_overrides(params):
    fitted = [_inst("dead_zone", "left_knee_pitch", [1.5]), _inst("dead_zone", "right_hip_roll", [0.7]),
              _inst("coulomb_viscous", "right_hip_yaw", [2.0, 0.4]), _inst("tendon_stiffness", "left_knee_pitch", [0.8]),
              _inst("tendon_stiffness", "right_ankle_pitch", [1.2]), _inst("delay", "left_hip_pitch", [0.03])]
    env = fitted_to_overrides(fitted, NAMES, params, DT)
    o = env.overrides
    assert o["plant.enabled"] is True
    assert o["plant.deadband"] == [0, 0, 0, 1.5, 0, 0, 0.7, 0, 0, 0]
    assert o["plant.coulomb"] == [0, 0, 0, 0, 0, 0, 0, 2.0, 0, 0]
    assert o["plant.viscous"] == [0, 0, 0, 0, 0, 0, 0, 0.4, 0, 0]
    assert o["plant.stiffness_scale"] == pytest.approx(2.0 / (1 / 0.8 + 1 / 1.2))  # mean compliance: 0.96
    assert o["plant.extra_delay_steps"] == 2  # 30 ms / 20 ms = 1.5 -> rounds half up
    assert any("one tendon stiffness" in n for n in env.notes) and any("whole policy steps" in n for n in env.notes)
    assert fitted_to_overrides([_inst("delay", "left_hip_pitch", [0.029])], NAMES, params, DT).overrides[
        "plant.extra_delay_steps"] == 1
    measured = fitted_to_overrides(fitted, NAMES, params, DT, action_delay_s=0.02)
    assert measured.overrides["plant.extra_delay_steps"] == 1


def test_exported_effects_map_like_instances(params, tmp_path):
    fitted = [_inst("dead_zone", "left_hip_pitch", [1.1]), _inst("coulomb_viscous", "left_ankle_pitch", [1.8, 0.25]),
              _inst("tendon_stiffness", "right_knee_pitch", [0.85])]
    _, loaded = export_params(params, fitted, [], NAMES, tmp_path / "fitted.toml")
    assert len(loaded.effects) == 3
    a = fitted_to_overrides(fitted, NAMES, params, DT).overrides
    b = fitted_to_overrides(loaded.effects, NAMES, params, DT).overrides
    assert a == b
    assert b["plant.coulomb"][4] == 1.8 and b["plant.viscous"][4] == 0.25 and b["plant.stiffness_scale"] == 0.85


def test_unrepresentable_effects(params):
    lag = [_inst("motor_lag", "left_hip_pitch", [0.01])]
    with pytest.raises(ValueError, match="motor_lag@left_hip_pitch has no counterpart"):
        fitted_to_overrides(lag, NAMES, params, DT)
    loose = fitted_to_overrides(lag + [_inst("sensor_offset_scale", "left_hip_roll", [0.1, 1.0])], NAMES, params, DT,
                                strict=False)
    assert loose.overrides["plant.deadband"] == [0.0] * D and loose.overrides["plant.extra_delay_steps"] == 0
    assert any("motor_lag" in n for n in loose.notes) and any("sensor effect" in n for n in loose.notes)
    stribeck = fitted_to_overrides([_inst("stribeck", "left_knee_pitch", [1.2, 2.0, 0.1, 0.3])], NAMES, params, DT)
    assert stribeck.overrides["plant.coulomb"][3] == 1.2 and stribeck.overrides["plant.viscous"][3] == 0.3
    assert any("dF" in n for n in stribeck.notes)


@pytest.mark.parametrize("effects, message", [
    ([{"name": "dead_zone", "joint": "left_toe", "params": {"delta": 1.0}}], "unknown joint"),
    ([{"name": "dead_zone", "joint": "left_hip_pitch", "params": {"delta": -1.0}}], "outside its physical"),
    ([{"name": "dead_zone", "joint": "left_hip_pitch", "params": {"delta": 1.0}}] * 2, "given twice"),
    ([{"name": "tendon_stiffness", "joint": "left_hip_pitch", "params": {"s": 0.8}}], "has no tendon"),
    ([{"name": "stribeck", "joint": "left_knee_pitch", "params": {"F_c": 1.0}},
      {"name": "coulomb_viscous", "joint": "left_knee_pitch", "params": {"F_c": 1.0}}], "two friction models"),
    (["dead_zone"], "expected EffectInstance or a dict"),
])
def test_bad_effects_raise(params, effects, message):
    with pytest.raises(ValueError, match=message):
        fitted_to_overrides(effects, NAMES, params, DT)


def test_bad_policy_dt_raises(params):
    with pytest.raises(ValueError, match="policy_dt"):
        fitted_to_overrides([], NAMES, params, 0.0)


PLANT_PJ = {"plant.enabled": True, "plant.deadband": [0.8, 1.0, 1.2, 0.9, 1.4, 1.3, 0.9, 1.1, 1.0, 0.8],
            "plant.coulomb": [2.0, 1.5, 2.5, 2.0, 1.8, 2.2, 1.6, 2.4, 2.0, 1.7], "plant.viscous": 0.3,
            "plant.extra_delay_steps": 1, "plant.stiffness_scale": 0.8,
            "actuator.model": "coupled", "actuator.elastic": "residual", "actuator.apply_motor_error": True}


def test_plant_to_effects_round_trip(params):
    truth = plant_to_effects(PLANT_PJ, NAMES, params, DT)
    delay = [t for t in truth if t["name"] == "delay"]
    assert delay == [{"name": "delay", "joint": "all", "params": {"d": DT}}]
    assert sum(t["name"] == "tendon_stiffness" for t in truth) == 4  # knee and ankle motors of both legs
    back = fitted_to_overrides([t for t in truth if t["name"] != "delay"], NAMES, params, DT,
                               action_delay_s=delay[0]["params"]["d"]).overrides
    assert back["plant.deadband"] == PLANT_PJ["plant.deadband"]
    assert back["plant.coulomb"] == PLANT_PJ["plant.coulomb"] and back["plant.viscous"] == [0.3] * D
    assert back["plant.stiffness_scale"] == pytest.approx(0.8) and back["plant.extra_delay_steps"] == 1
    assert plant_to_effects({"plant.enabled": False, "plant.coulomb": 2.0}, NAMES, params, DT) == []


# ---------------------------------------------------------------------------------------- scripted plant rollout
STEPS = 200  # 4 s at 50 Hz per env


@pytest.fixture(scope="module")
def scripted():
    """Two envs of biped_jump on the per-joint plant driven by a fixed sum of sines (no policy)."""
    from legged_tendon.envs.registry import make_env
    from legged_tendon.rl.play import eval_overrides
    from legged_tendon.rl.rollout import record

    wp.config.log_level = wp.LOG_WARNING
    env, _ = make_env("biped_jump", {**eval_overrides(2, nominal=True), **PLANT_PJ, "env.episode_length_s": 100.0},
                      device="cpu", seed=0)
    rng = np.random.default_rng(0)
    f, ph = rng.uniform(0.3, 2.0, (3, D)), rng.uniform(0, 6, (3, D))
    t = np.arange(STEPS) * env.dt
    acts = torch.tensor(0.25 * np.sin(2 * np.pi * f[None] * t[:, None, None] + ph[None]).sum(1) / 1.5,
                        dtype=torch.float32)
    k = iter(range(STEPS))
    ro = record(env, lambda obs: acts[next(k)].repeat(env.num_envs, 1), STEPS)
    info = {"params": env.actuator_params, "names": list(env.joint_names), "substep_dt": float(env.cfg.sim.dt),
            "robot": env.robot.name, "elastic": str(env.cfg.actuator.elastic), "dt": float(env.dt)}
    return ro, info


def _log(scripted, sensors):
    from legged_tendon.studies.closed_loop import plant_log

    ro, i = scripted
    return plant_log(ro, i["params"], i["names"], i["substep_dt"], [0, 1], robot=i["robot"], elastic=i["elastic"],
                     sensors=sensors, seed=3)


def test_rollout_log_is_replayed_exactly_by_the_plant_effects(scripted):
    from legged_tendon.studies.closed_loop import INVALID, replay_data
    from legged_tendon.sysid.model import Model

    ro, i = scripted
    log = _log(scripted, None)
    A = i["params"].torque_map()
    ok = log[INVALID][:, 0] < 0.5
    direct = [0, 1, 2, 5, 6, 7]  # motors without a tendon: encoders read exactly A^T q
    err = (log["m_pos"] - tr.joint_to_motor_pos(log["q"], A, 2))[ok][:, direct]
    assert np.abs(err).max() < 1e-5
    raw_q = np.concatenate([ro.channels["q"][:, e] for e in (0, 1)]).astype(np.float64)
    raw = (log["m_pos"] - tr.joint_to_motor_pos(raw_q, A, 2))[ok][:, direct]
    assert np.abs(raw).max() > 1e-3  # the state after the step is not what the chain saw
    data = replay_data(log, i["params"])
    truth = plant_to_effects(PLANT_PJ, i["names"], i["params"], i["dt"])
    insts = [EffectInstance(get_effect(t["name"]), i["names"].index(t["joint"]),
                            get_effect(t["name"]).to_vector(t["params"]))
             for t in truth if t["name"] in ("dead_zone", "coulomb_viscous")]
    v = data.valid
    for model, limit in ((Model(data, insts), 5e-3), (Model(data, ()), None)):
        out = model.outputs()
        worst = max(np.abs(out[c] - data.measured[c])[v].max() for c in ("tau_m", "tau_j"))
        if limit is not None:
            assert worst < limit, f"plant effects replay the rollout to {worst:.3g} N*m"
        else:
            assert worst > 0.5  # without them the replay is far off


def test_identification_recovers_the_plant(scripted):
    """Tolerances: tendon stiffness s within 0.02, dead zone within 0.1 N*m, Coulomb friction within
    0.3 N*m, viscous friction within 0.25 N*m*s/rad; at least 90 % of the parameters inside their
    95 % intervals; no effect the plant does not have; the action delay exact."""
    from legged_tendon.studies.closed_loop import action_delay, compare_with_truth, identify, replay_data
    from legged_tendon.sysid.sensors import SensorConfig

    _, i = scripted
    log = _log(scripted, SensorConfig(delay_s=0.0))
    ident = identify(replay_data(log, i["params"]), max_rounds=4)
    truth = plant_to_effects(PLANT_PJ, i["names"], i["params"], i["dt"])
    rows, missed = compare_with_truth(ident.fit, truth, i["names"])
    assert missed == []
    assert {inst.name for inst in ident.instances} <= {"dead_zone", "coulomb_viscous", "stribeck", "tendon_stiffness"}
    tol = {"s": 0.02, "delta": 0.1, "F_c": 0.3, "b": 0.25}
    for r in rows:
        if r["truth"] is not None:
            assert abs(r["value"] - r["truth"]) <= tol.get(r["param"], 0.3), r
    judged = [r for r in rows if r["inside"] is not None]
    assert len(judged) >= 34 and sum(r["inside"] for r in judged) >= 0.9 * len(judged)
    assert action_delay(log).steps == 1
    mapped = fitted_to_overrides(list(ident.instances), i["names"], i["params"], i["dt"],
                                 action_delay_s=action_delay(log).seconds).overrides
    np.testing.assert_allclose(mapped["plant.deadband"], PLANT_PJ["plant.deadband"], atol=0.1)
    np.testing.assert_allclose(mapped["plant.coulomb"], PLANT_PJ["plant.coulomb"], atol=0.3)
    assert mapped["plant.stiffness_scale"] == pytest.approx(0.8, abs=0.02) and mapped["plant.extra_delay_steps"] == 1
