"""Replay throughput of the workbench's model replays, in samples x candidate parameter sets per second:

    python legged_tendon/scripts/benchmark_replay.py --device cpu
    python legged_tendon/scripts/benchmark_replay.py --device cuda:0 --samples 2000 --candidates 256

One simulated log (the biped's scripted crouch, ``sysid.newton.logs.record_crouch_log``, 50 Hz, motor
strength 0.9, recorded on the CPU whatever ``--device``; or ``--log``) is replayed for C candidates by
four methods, all in this run:

    numpy_ref      the actuator chain's NumPy backend (``actuator.numpy_chain.chain_step``), one
                   call per sample on (C, D) arrays (candidates as rows), measured motor positions
    sysid_replay   the workbench's actuator-domain replay (``sysid`` chain, float64, all samples at once
                   per stage): C candidate parameter sets of a coulomb_viscous effect at the left knee
    warp_chain     the Warp backend (``actuator.warp_chain.WarpChain``) with the candidates as envs, one launch per sample,
                   measured motor positions (m_meas path): ``WindowedReplay`` in one window of all T samples;
                   "eager" launches and a captured "graph"
    warp_windows   the Warp backend batched over windows (``sysid.warp_replay.WindowedReplay``): the T samples
                   cut into windows of --window samples, each started --burn_in samples early, all
                   windows x candidates as envs of one chain (window + burn_in launches, graph-captured);
                   once varying the motor strength (agree: against numpy_ref; "device only": the result left
                   on the device; "cost per candidate": the squared tau_m error per candidate reduced on the
                   device, C numbers copied back, what a grid search needs), and once the
                   same coulomb_viscous@knee candidates as sysid_replay (agree: against one window)
    newton         whole-robot k-step multiple shooting in Newton (``sysid.NewtonBackend``): C x W
                   worlds (W windows of k samples), chain + physics

numpy_ref, warp_chain and newton vary the motor strength per candidate (C values in [0.7, 1.1), the
log's 0.9 among them); numpy_ref and sysid_replay always run on the CPU. Each method runs
once untimed (compilation, simulator build), then ``--repeats`` times; the table shows the median.
"agree" is the largest |tau_m| difference against numpy_ref (N*m), or for newton the q fit % of the
true candidate (strength 0.9, when it is in the grid). This is a benchmark, not a test.
"""

from __future__ import annotations

import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from typing import Any

os.environ.setdefault("GIT_PYTHON_REFRESH", "quiet")
os.environ.setdefault("MUJOCO_GL", "disable")

import numpy as np
import warp as wp

from legged_tendon.utils.parser import OneLineParser

RATE_HZ = 50.0


def cpu_name() -> str:
    from legged_tendon.scripts.benchmark_kernels import cpu_name as name

    return name()


def timed(fn: Callable[[], Any], device: str, repeats: int) -> tuple[float, Any]:
    """(median seconds, last result) of ``repeats`` calls after one untimed warm-up call."""
    out = fn()
    wp.synchronize_device(device)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        wp.synchronize_device(device)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


class ChainInputs:
    """The log's replay inputs for the chain, (T, D): q, qd (rad, rad/s), joint targets q_target (rad),
    measured motor positions m_pos (rad), and the first logged applied motor torque (N*m). One chain
    evaluation per sample (the simulator's substeps are not in a log)."""

    def __init__(self, log):
        self.q, self.qd = log["q"], log["qd"]
        self.target, self.m_pos = log["q_target"], log["m_pos"]
        self.tau0 = log["tau_m"][0]
        self.T, self.D = self.q.shape


def numpy_replay(spec, x: ChainInputs, C: int, strengths: np.ndarray) -> np.ndarray:
    """(T, C, D) applied motor torque from the NumPy backend, one sample at a time."""
    from legged_tendon.actuator.numpy_chain import chain_step

    out = np.empty((x.T, C, x.D))
    tau_prev = np.repeat(x.tau0[None], C, axis=0)
    ones = np.ones((C, 1))
    st = np.repeat(strengths[:, None], x.D, axis=1)
    for t in range(x.T):
        r = chain_step(spec, ones * x.q[t], ones * x.qd[t], ones * x.target[t], tau_prev, strength=st,
                       m_meas=ones * x.m_pos[t])
        tau_prev = out[t] = r["tau_m"]
    return out


def sysid_replay_fn(log, params, C: int, rng: np.random.Generator) -> Callable[[], dict]:
    from legged_tendon.sysid.data import prepare
    from legged_tendon.sysid.model import Model

    data = prepare(log, params)
    inst, thetas = knee_friction_candidates(log, C, rng)
    model = Model(data)
    return lambda: model.predict_all([inst], [thetas], C)


def replay_inputs(log, x: ChainInputs):
    """The log's inputs for ``sysid.warp_replay.WindowedReplay`` (joint targets as the replay chain's actions)."""
    from legged_tendon.sysid.warp_replay import ReplayInputs

    return ReplayInputs(x.q, x.qd, x.target, x.m_pos, np.asarray(log["tau_m"], dtype=np.float64))


def knee_friction_candidates(log, C: int, rng: np.random.Generator) -> tuple[Any, np.ndarray]:
    """The effect instance and (C, P) parameters sysid_replay varies: coulomb_viscous at the left knee,
    random F_c (N*m) and b (N*m*s/rad), v_c at its null."""
    from legged_tendon.actuator.effects import EffectInstance, get_effect

    eff = get_effect("coulomb_viscous")
    inst = EffectInstance(eff, log.joint_names.index("left_knee_pitch"), eff.null())
    thetas = np.tile(eff.null(), (C, 1))
    thetas[:, 0] = rng.uniform(0.0, 3.0, C)
    thetas[:, 1] = rng.uniform(0.0, 1.0, C)
    return inst, thetas


def windows_rows(spec, log, x: ChainInputs, C: int, strengths: np.ndarray, ref: np.ndarray | None, device: str,
                 args, report) -> None:
    """The warp_windows rows: motor strength (agree: numpy_ref) and knee friction (agree: one window)."""
    from legged_tendon.sysid.warp_replay import WindowedReplay

    inp = replay_inputs(log, x)
    dt = 1.0 / RATE_HZ
    rep = WindowedReplay(spec, inp, C, args.window, args.burn_in, device=device, dt=dt)
    rep.set_candidates(strength=np.repeat(strengths[:, None], spec.D, axis=1))
    s, out = timed(rep, device, args.repeats)
    agree = f"{np.max(np.abs(out - ref)):.2e}" if ref is not None else "-"
    report(f"warp_windows (W={rep.W})", device, "motor strength", C * x.T, s, agree)
    s_dev, _ = timed(rep.run, device, args.repeats)  # without the host copy of the (T, C, D) result
    report("  device only", device, "motor strength", C * x.T, s_dev, "-")
    rep.set_target(np.asarray(log["tau_m"], dtype=np.float64))
    s_cost, _ = timed(rep.cost, device, args.repeats)  # the replay + its squared error per candidate, C numbers back
    report("  cost per candidate", device, "motor strength", C * x.T, s_cost, "-")
    inst, thetas = knee_friction_candidates(log, C, np.random.default_rng(0))
    fspec = spec.with_effects([inst])

    def friction_replay(window: int, burn: int) -> WindowedReplay:
        r = WindowedReplay(fspec, inp, C, window, burn, device=device, dt=dt)
        th = np.zeros((C,) + tuple(r.chain.theta.shape[1:]))
        th[:, 0, : thetas.shape[1]] = thetas
        r.set_candidates(theta=th)
        return r

    win, whole = friction_replay(args.window, args.burn_in), friction_replay(x.T, 0)
    s_fric, _ = timed(win.run, device, args.repeats)
    agree = f"{np.max(np.abs(win() - whole())):.2e} *"
    report(f"warp_windows (W={win.W})", device, "coulomb_viscous@knee", C * x.T, s_fric, agree)
    print(f"# warp_windows: {rep.W} windows x {C} candidates = {rep.W * C} envs, {rep.steps} launches per replay "
          f"(window {args.window} + burn-in {args.burn_in} samples); 'device only' and the coulomb_viscous row "
          f"leave the result on the device, 'cost per candidate' copies C numbers back; * agree against the same "
          f"replay in one window")


def main(argv: list[str] | None = None) -> int:
    from legged_tendon.utils.warp_log import quiet_warp

    quiet_warp()  # Warp at warnings: no banner, no module-load lines
    ap = OneLineParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu", help="Warp/torch device: cpu or cuda:N")
    ap.add_argument("--samples", type=int, default=500, help="log samples T (50 Hz)")
    ap.add_argument("--candidates", type=int, default=8, help="candidate parameter sets C")
    ap.add_argument("--k", type=int, default=20, help="samples per shooting window (newton)")
    ap.add_argument("--window", type=int, default=25, help="samples per window (warp_windows)")
    ap.add_argument("--burn_in", type=int, default=5, help="samples each window runs before its own (warp_windows)")
    ap.add_argument("--repeats", type=int, default=3, help="timed calls per method (median reported)")
    ap.add_argument("--log", default=None, help="replay this rollout log instead of recording one")
    ap.add_argument("--skip", default="", help="comma-separated methods to skip (numpy_ref, sysid_replay, "
                    "warp_chain, warp_windows, newton)")
    args = ap.parse_args(argv)
    if args.samples < 150 or args.candidates < 1 or args.k < 1 or args.repeats < 1 or args.window < 1 or args.burn_in < 0:
        ap.error("--samples must be >= 150 (3 s at 50 Hz: the fit needs a training and a held-out split); "
                 "--candidates, --k, --repeats and --window >= 1, --burn_in >= 0")
    skip = {s.strip() for s in args.skip.split(",") if s.strip()}
    wp.init()
    try:
        dev = wp.get_device(args.device)
    except (RuntimeError, ValueError) as exc:
        ap.error(f"--device {args.device}: {exc}")
    from legged_tendon.measurements import read_log
    from legged_tendon.sysid.newton.backend import NewtonBackend, ShootingConfig, replay_spec, task_setup
    from legged_tendon.sysid.newton.logs import record_crouch_log

    hw = dev.name if dev.is_cuda else cpu_name()
    print(f"# warp {wp.config.version}, numpy {np.__version__}, device {dev.alias} ({hw}), "
          f"{os.cpu_count()} CPU cores, python {platform.python_version()}")
    print(f"# command: python {' '.join(sys.argv)}")
    t_all = time.perf_counter()
    if args.log:
        log = read_log(args.log, required=["q", "qd", "q_target", "m_pos", "tau_m", "tau_cmd"])
        if log.num_samples < args.samples:
            ap.error(f"--log has {log.num_samples} samples, fewer than --samples {args.samples}")
        log = log.slice(None, float(log.time[args.samples - 1]) + 0.5 / log.rate_hz)
    else:
        t0 = time.perf_counter()
        # one env stepped sample by sample: the CPU records it faster than a GPU would (2000 samples took 188 s
        # on an H200, eager launches of one world); the replays below run on --device
        log = record_crouch_log(seconds=args.samples / RATE_HZ, strength=0.9, device="cpu")
        print(f"# recorded a {log.num_samples}-sample crouch log at {log.rate_hz:g} Hz on the CPU in "
              f"{time.perf_counter() - t0:.1f} s (not timed below)")
    setup = task_setup(str(log.meta.get("task", "biped_jump")))
    params = setup.actuator_params
    spec = replay_spec(setup, "P")
    C, T = args.candidates, log.num_samples
    strengths = 0.9 + (0.4 / C) * (np.arange(C) - C // 2)   # in [0.7, 1.1), the truth 0.9 at C // 2
    x = ChainInputs(log)
    ref = None
    print(f"{'method':20s} {'device':>7s} {'varies':21s} {'T':>6s} {'C':>5s} {'median s':>9s} {'samples*cand/s':>15s} "
          f"{'agree':>12s}")

    def report(name: str, device: str, varies: str, n: int, s: float, agree: str) -> None:
        print(f"{name:20s} {device:>7s} {varies:21s} {T:6d} {C:5d} {s:9.4f} {n / s:15.4g} {agree:>12s}", flush=True)

    if "numpy_ref" not in skip or "warp_chain" not in skip:
        s, ref = timed(lambda: numpy_replay(spec, x, C, strengths), "cpu", args.repeats)
        if "numpy_ref" not in skip:
            report("numpy_ref", "cpu", "motor strength", C * T, s, "-")
    if "sysid_replay" not in skip:
        fn = sysid_replay_fn(log, params, C, np.random.default_rng(0))
        s, _ = timed(fn, "cpu", args.repeats)
        report("sysid_replay", "cpu", "coulomb_viscous@knee", C * T, s, "-")
    if "warp_chain" not in skip:
        from legged_tendon.sysid.warp_replay import WindowedReplay

        for mode in ("eager", "graph"):  # one window of all T samples: the sequential replay
            rep = WindowedReplay(spec, replay_inputs(log, x), C, x.T, 0, device=dev.alias, graph=mode == "graph",
                                 dt=1.0 / RATE_HZ)
            rep.set_candidates(strength=np.repeat(strengths[:, None], spec.D, axis=1))
            s, out = timed(rep, dev.alias, args.repeats)
            agree = f"{np.max(np.abs(out - ref)):.2e}" if ref is not None else "-"
            report(f"warp_chain ({mode})", dev.alias, "motor strength", C * T, s, agree)
    if "warp_windows" not in skip:
        windows_rows(spec, log, x, C, strengths, ref, dev.alias, args, report)
    if "newton" not in skip:
        from legged_tendon.sysid.compare import compare_prediction

        cands = [{"strength": float(v)} for v in strengths]
        backend = NewtonBackend(cands, ShootingConfig(k=args.k, device=dev.alias), select="first")
        t0 = time.perf_counter()
        backend.run(log)
        build = time.perf_counter() - t0
        s, res = timed(lambda: backend.run(log), dev.alias, args.repeats)
        true = [i for i, v in enumerate(strengths) if abs(v - 0.9) < 1e-9]
        agree = f"fit {compare_prediction(res.prediction(true[0])).fit('q'):.2f} %" if true else "-"
        report(f"newton (k={args.k})", dev.alias, "motor strength", C * (T - 1), s, agree)
        W = res.window_starts.size
        print(f"# newton: {C} x {W} = {C * W} worlds, {res.substeps} physics substeps per sample; first call "
              f"{build:.1f} s (simulator build + compile, not timed)")
    print(f"# total {time.perf_counter() - t_all:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
