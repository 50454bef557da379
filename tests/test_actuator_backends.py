"""The two backends of the actuator model agree: the Warp chain (the simulator) and the NumPy chain (the
workbench), both built from the same parameter file, on random batches of >= 1000 envs.

* the nominal chain: ``WarpChain.step`` = ``numpy_chain.chain_step`` (P and T control, both models, a symmetric
  and the four-quadrant bound mode: both ends of every bound interval);
* every library effect: a trajectory of the Warp chain with the effect (per-env random parameters and
  motor strengths) = the workbench's ``run_chain`` over the same logged signals (the command and the
  clip bound the simulated controller produced, q, qd), output by output (tau_m, tau_j, sensor, encoders).
"""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp
from conftest import N_ENVS

from legged_tendon.actuator.effects import EffectInstance, effect_names, get_effect
from legged_tendon.actuator.numpy_chain import ChainInputs, chain_step, run_chain
from legged_tendon.actuator.spec import ActuatorSpec, ChainUse
from legged_tendon.actuator.warp_chain import WarpChain

T = 24        # chain steps of each trajectory
DT = 0.004    # chain step, s
D = 10


def _random_state(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    f = lambda a: a.astype(np.float32)
    return {"q": f(rng.uniform(-0.6, 0.6, (n, D))), "qd": f(rng.uniform(-12.0, 12.0, (n, D))),
            "a": f(rng.uniform(-1.2, 1.2, (n, D))), "tau_prev": f(rng.uniform(-40.0, 40.0, (n, D)))}


@pytest.mark.parametrize("bound_mode", ["paper", "dc_motor"])
@pytest.mark.parametrize("model", ["coupled", "direct"])
@pytest.mark.parametrize("control_type", ["P", "T"])
def test_nominal_step_matches_numpy(params, device, rng, model, control_type, bound_mode):
    spec = ActuatorSpec.build(params.replace(bound_mode=bound_mode), ChainUse(model=model, control_type=control_type, action_scale=(0.4,) * 5,
                                               kp=(300.0, 300.0, 150.0, 300.0, 150.0), elastic="stretch"))
    n = N_ENVS
    s = _random_state(rng, n)
    K = rng.uniform(0.8, 1.2, n) * params.K
    lam = np.clip(np.tile(params.lam, 2) + rng.uniform(-0.02, 0.02, (n, D)), 0.0, 0.2)
    eps = rng.uniform(0.01, 0.1, n)
    strength = rng.uniform(0.9, 1.1, (n, D))
    ch = WarpChain(spec, n, device)
    ch.set_env_params(K=K, lam=lam if model == "coupled" else None, eps=eps, strength=strength)
    ch.tau_prev.assign(s["tau_prev"])
    jf = wp.zeros((n, D), dtype=float, device=device)
    ch.step(wp.array(s["q"], device=device), wp.array(s["qd"], device=device), wp.array(s["a"], device=device), jf)
    f64 = lambda a: a.astype(np.float64)
    ref = chain_step(spec, f64(s["q"]), f64(s["qd"]), f64(s["a"]), f64(s["tau_prev"]), K=K,
                     lam=lam if model == "coupled" else None, eps=eps, strength=strength)
    for k in ("m_pos", "tau_cmd", "dtau", "tau_j_safe", "tau_j_safe_lo", "b_j_clip", "b_j_clip_lo", "tau_m_bound",
              "tau_m_bound_lo", "tau_m", "tau_j"):
        got, want = ch.buffers[k].numpy(), ref[k]
        scale = max(float(np.max(np.abs(want))), 1e-6)
        np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4 * scale, err_msg=k)
    np.testing.assert_allclose(jf.numpy(), ref["tau_j"], rtol=1e-4, atol=1e-4 * float(np.abs(ref["tau_j"]).max()))
    np.testing.assert_allclose(ch.penalty.numpy(), ref["penalty"], rtol=1e-4, atol=1e-3)


def _columns(spec: ActuatorSpec, eff) -> list[int]:
    return [c for c in range(spec.D) if eff.applicable(spec, c)]


def _record(ch: WarpChain, traj: dict, keys: tuple[str, ...], device) -> dict[str, np.ndarray]:
    """Step the Warp chain through ``traj`` (T steps) and record the named buffers, (T, N, D) each."""
    n = traj["q"].shape[1]
    rec = {k: np.zeros((T, n, D)) for k in keys}
    jf = wp.zeros((n, D), dtype=float, device=device)
    for t in range(T):
        ch.step(wp.array(traj["q"][t], device=device), wp.array(traj["qd"][t], device=device),
                wp.array(traj["a"][t], device=device), jf)
        for k in rec:
            rec[k][t] = ch.buffers[k].numpy()
    return rec


def _trajectory(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    """Smooth random joint motion and commands (T, N, D), float32."""
    t = (np.arange(T) * DT)[:, None, None]
    f = rng.uniform(1.0, 6.0, (1, n, D))
    ph = rng.uniform(0.0, 2 * np.pi, (1, n, D))
    amp = rng.uniform(0.1, 0.7, (1, n, D))
    q = amp * np.sin(2 * np.pi * f * t + ph)
    qd = amp * 2 * np.pi * f * np.cos(2 * np.pi * f * t + ph) * rng.uniform(0.5, 3.0, (1, n, D))
    a = np.sin(2 * np.pi * rng.uniform(2.0, 15.0, (1, n, D)) * t + ph) * rng.uniform(0.02, 1.3, (1, n, D))
    return {k: v.astype(np.float32) for k, v in (("q", q), ("qd", qd), ("a", a))}


@pytest.mark.parametrize("name", [n for n in effect_names() if get_effect(n).simulatable()])
def test_effect_warp_stage_matches_numpy_stage(params, device, rng, name):
    eff = get_effect(name)
    n = N_ENVS
    peak = np.tile(params.peak_torque, 2)
    use = ChainUse(control_type="T", action_scale=tuple(params.peak_torque), elastic="stretch")
    probe = ActuatorSpec.build(params, use, effects=())
    cols = _columns(probe, eff)
    assert cols, f"{name} applies to no column"
    col = cols[-1]  # the right leg's (catches leg-offset bugs)
    spec = probe.with_effects([EffectInstance(eff, col, eff.null())])
    ch = WarpChain(spec, n, device, dt=DT)
    theta = np.stack([eff.random_params(rng, probe, col) for _ in range(n)])
    theta[: n // 8] = eff.null()  # some envs at the null value
    th = np.zeros(tuple(ch.theta.shape))
    th[:, 0, : theta.shape[1]] = theta
    strength = rng.uniform(0.9, 1.1, (n, D))
    ch.set_env_params(theta=th, strength=strength)
    traj = _trajectory(rng, n)
    rec = _record(ch, traj, ("tau_cmd", "tau_m_bound", "tau_m_bound_lo", "tau_m", "tau_m_meas", "tau_j", "tau_j_meas",
                             "enc", "q_meas"), device)
    assert np.abs(rec["tau_cmd"]).max() > 0.5 * peak.max()  # the commands reach the clip
    worst = {}
    for e in range(n):
        # the workbench sees what a log holds: the joint encoders' reading
        inp = ChainInputs.build(spec, tau_cmd=rec["tau_cmd"][:, e], bound=rec["tau_m_bound"][:, e],
                                bound_lo=rec["tau_m_bound_lo"][:, e], q=rec["q_meas"][:, e], qd=traj["qd"][:, e], dt=DT,
                                elastic="stretch", strength=strength[e], tau_prev0=np.zeros(D))
        sig, _ = run_chain(inp, [EffectInstance(eff, col, theta[e])])
        for k, want in (("tau_m", sig.tau_m[0]), ("tau_m_meas", sig.outputs()["tau_m"][0]),
                        ("tau_j_meas", sig.tau_j_meas[0]), ("enc", sig.enc[0])):
            # encoder errors are differences of motor angles of a few rad: float32 resolves ~1e-6 rad of them
            scale = 1e-2 if k == "enc" else float(np.abs(want).max()) + 1e-9
            worst[k] = max(worst.get(k, 0.0), float(np.abs(rec[k][:, e] - want).max()) / scale)
    for k, v in worst.items():
        assert v < 2e-4, f"{name}@{spec.joint_names[col]}: {k} differs by {v:.2e} (relative to its scale)"
    # the effect changed something in envs away from its null (the test is not vacuous)
    base = ActuatorSpec.build(params, use, effects=())
    inp = ChainInputs.build(base, tau_cmd=rec["tau_cmd"][:, -1], bound=rec["tau_m_bound"][:, -1],
                            bound_lo=rec["tau_m_bound_lo"][:, -1], q=traj["q"][:, -1],
                            qd=traj["qd"][:, -1], dt=DT, elastic="stretch", strength=strength[-1],
                            tau_prev0=np.zeros(D))
    nominal, _ = run_chain(inp, [])
    moved = sum(float(np.abs(getattr(nominal, ch_name)[0] - rec[k][:, -1]).max()) for ch_name, k in
                (("tau_m", "tau_m"), ("tau_j_meas", "tau_j_meas"), ("enc", "enc")))
    assert moved > 0.0, f"{name}: no output differs from the nominal chain"


def test_replay_clips_with_both_ends_of_the_bound(params, device, rng):
    """The four-quadrant DC line gives clip intervals that need not contain 0: the workbench's replay of a
    Warp-chain trajectory (logged command, both logged bound ends) reproduces tau_m and tau_j; with the lower
    end dropped (a symmetric bound) it does not."""
    spec = ActuatorSpec.build(params.replace(bound_mode="dc_motor"),
                              ChainUse(control_type="T", action_scale=tuple(params.peak_torque), elastic="none"))
    n = 64
    ch = WarpChain(spec, n, device, dt=DT)
    traj = _trajectory(rng, n)
    traj["qd"] = (traj["qd"] * 4.0).astype(np.float32)  # beyond the no-load speeds
    rec = _record(ch, traj, ("tau_cmd", "tau_m_bound", "tau_m_bound_lo", "tau_m", "tau_j"), device)
    assert (rec["tau_m_bound_lo"] > 0.5).any() and (rec["tau_m_bound"] < -0.5).any()
    moved = 0.0
    for e in range(n):
        kw = dict(tau_cmd=rec["tau_cmd"][:, e], bound=rec["tau_m_bound"][:, e], q=traj["q"][:, e],
                  qd=traj["qd"][:, e], dt=DT, elastic="none", tau_prev0=np.zeros(D))
        sig, _ = run_chain(ChainInputs.build(spec, bound_lo=rec["tau_m_bound_lo"][:, e], **kw), [])
        for k in ("tau_m", "tau_j"):
            np.testing.assert_allclose(getattr(sig, k)[0], rec[k][:, e], rtol=1e-5,
                                       atol=1e-5 * float(np.abs(rec[k]).max()), err_msg=k)
        sym, _ = run_chain(ChainInputs.build(spec, **kw), [])
        moved = max(moved, float(np.abs(sym.tau_m[0] - rec["tau_m"][:, e]).max()))
    assert moved > 1.0


def test_every_builtin_effect_is_simulatable():
    missing = [n for n in effect_names() if not get_effect(n).simulatable()]
    assert not missing, f"effects without a Warp stage: {missing}"


@pytest.mark.parametrize("name", ["cogging", "thermal_derating"])
def test_an_effect_the_current_does_not_carry_is_not_in_the_current_sensor_output(params, device, rng, name):
    """Cogging and thermal derating change the torque that drives the joints, not the motor current: in both
    backends the current-sensor output tau_m is the nominal chain's, the applied torque and tau_j are not."""
    from legged_tendon.actuator.effects import get_effect as get
    eff = get(name)
    assert not eff.current_sensed and get("dead_zone").current_sensed
    use = ChainUse(control_type="T", action_scale=tuple(params.peak_torque), elastic="stretch")
    probe = ActuatorSpec.build(params, use, effects=())
    col = _columns(probe, eff)[-1]
    theta = np.array({"cogging": [1.5, 0.0, 6.0], "thermal_derating": [0.008, 0.5]}[name])  # large, fast
    spec = probe.with_effects([EffectInstance(eff, col, theta)])
    n = 4
    ch = WarpChain(spec, n, device, dt=DT)
    th = np.zeros(tuple(ch.theta.shape))
    th[:, 0, : theta.size] = theta
    ch.set_env_params(theta=th)
    rec = _record(ch, _trajectory(rng, n), ("tau_cmd", "tau_m_bound", "tau_m_bound_lo", "u", "tau_m", "tau_m_meas",
                                            "tau_j", "q_meas"), device)
    lam = np.tile(params.lam, 2)
    # the current sensor's torque is the clipped command through the nominal gain (no effect at the motor stage
    # that the current carries): s = 1, (1 - lambda)
    clipped = np.clip(rec["tau_cmd"], rec["tau_m_bound_lo"], rec["tau_m_bound"])
    assert np.allclose(rec["tau_m_meas"], clipped * (1.0 - lam), atol=1e-4)
    diff = np.abs(rec["tau_m"] - rec["tau_m_meas"])[..., col]
    assert diff.max() > 0.05, f"{name}: the applied torque never departs from the sensed one"
    assert np.abs(np.delete(rec["tau_m"] - rec["tau_m_meas"], col, axis=-1)).max() < 1e-6  # only its motor
    inp = ChainInputs.build(spec, tau_cmd=rec["tau_cmd"][:, 0], bound=rec["tau_m_bound"][:, 0],
                            bound_lo=rec["tau_m_bound_lo"][:, 0], q=rec["q_meas"][:, 0], qd=np.zeros_like(rec["q_meas"][:, 0]),
                            dt=DT, elastic="stretch", tau_prev0=np.zeros(D))
    sig, _ = run_chain(inp, [EffectInstance(eff, col, theta)])
    assert np.allclose(sig.outputs()["tau_m"][0], clipped[:, 0] * (1.0 - lam), atol=1e-4)
    assert np.abs(sig.tau_m[0, :, col] - sig.outputs()["tau_m"][0, :, col]).max() > 0.05
