"""Time the actuator-chain kernels per call:

    python legged_tendon/scripts/benchmark_kernels.py --device cpu --envs 4096 16384
    python legged_tendon/scripts/benchmark_kernels.py --device cuda:0 --envs 4096 16384

Every public kernel of ``legged_tendon.kernels`` (the stage kernels and the fused ``WarpChain.step``)
is called with preallocated inputs and outputs (the allocation-free form used inside ``env.step``).
Each timing: one warm-up call (compiles the module), then ``--repeats`` blocks of back-to-back calls,
each block ending with ``wp.synchronize_device``; the table shows the median block time per call in
microseconds. "eager" includes the Python wrapper and launch overhead; "graph" replays the calls from
a captured graph (default on CUDA; ``--graph`` also on the CPU), which is how the training loop runs.
This is a benchmark, not a test: it asserts nothing about speed.
"""

from __future__ import annotations

import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import warp as wp

from legged_tendon.utils.parser import OneLineParser

NUM_LEGS = 2


def cpu_name() -> str:
    """CPU model from /proc/cpuinfo (Linux), else platform.processor()."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def make_calls(num_envs: int, device: str, seed: int = 0) -> dict[str, Callable[[], Any]]:
    """Name -> zero-argument callable running one kernel on preallocated random (N, D) arrays."""
    from legged_tendon import ROBOTS_DIR
    from legged_tendon.actuator.spec import ActuatorSpec, ChainUse
    from legged_tendon.actuator.warp_chain import WarpChain
    from legged_tendon.assets.actuator_params import load_actuator_params
    from legged_tendon.kernels import (
        ErrorModel,
        Transmission,
        bound_metrics,
        clip_and_penalty,
        joint_torque_bound,
        motor_torque_bound,
    )

    params = load_actuator_params(ROBOTS_DIR / "tendon_biped" / "actuators.toml")
    m = params.joints_per_leg
    d = NUM_LEGS * m
    rng = np.random.default_rng(seed)

    def arr(lo: float, hi: float, shape: tuple[int, ...] = (num_envs, d)) -> wp.array:
        return wp.array(rng.uniform(lo, hi, size=shape).astype(np.float32), dtype=float, device=device)

    def out(shape: tuple[int, ...] = (num_envs, d)) -> wp.array:
        return wp.zeros(shape, dtype=float, device=device)

    tile = lambda x: wp.array(np.tile(np.asarray(x, dtype=np.float32), NUM_LEGS), dtype=float, device=device)
    tr = Transmission(params.torque_map(), NUM_LEGS, device)
    em = ErrorModel(tr, params.r_m, params.tendon_stage, params.upstream)
    q, qd, tau, b = arr(-1.0, 1.0), arr(-20.0, 20.0), arr(-80.0, 80.0), arr(0.0, 150.0)
    m_c, m_t, lam, K = arr(-3.0, 3.0), arr(-3.0, 3.0), arr(0.05, 0.1), arr(5e5, 8e5, (num_envs,))
    eps = arr(0.05, 0.05, (num_envs,))
    k, p_lim, peak, w_max = (tile(params.k), tile(params.power_limit), tile(params.peak_torque),
                             tile(params.max_speed))
    y, y2 = out(), out()
    em_out = {name: out() for name in ("e1", "e2", "dtau_e", "dtau")}
    pen = out((num_envs,))
    default_q = (-0.4, 0.0, 0.0, 0.8, -0.4)
    chain = WarpChain(ActuatorSpec.build(params, ChainUse(control_type="P", default_q=default_q)), num_envs, device)
    plant = load_actuator_params(ROBOTS_DIR / "tendon_biped" / "plant_hidden_effects.toml")
    plant_chain = WarpChain(ActuatorSpec.build(plant, ChainUse(control_type="P", default_q=default_q)), num_envs,
                            device)
    actions, joint_f = arr(-1.0, 1.0), out()
    return {
        "Transmission.motor_to_joint_torque": lambda: tr.motor_to_joint_torque(tau, out=y),
        "Transmission.joint_to_motor_torque": lambda: tr.joint_to_motor_torque(tau, out=y),
        "Transmission.joint_to_motor_pos": lambda: tr.joint_to_motor_pos(q, out=y),
        "Transmission.motor_to_joint_pos": lambda: tr.motor_to_joint_pos(m_c, out=y),
        "ErrorModel": lambda: em(m_c, m_t, q, tau, lam, K, out=em_out),
        "joint_torque_bound (paper)": lambda: joint_torque_bound(qd, tau, k, p_lim, peak, w_max, eps, "paper",
                                                                 out=y),
        "motor_torque_bound (abs)": lambda: motor_torque_bound(b, tr, peak, "abs", out=y),
        "clip_and_penalty": lambda: clip_and_penalty(tau, b, 0.95, clipped=y, penalty=pen),
        "bound_metrics": lambda: bound_metrics(tau, qd, b, over=y, power=y2),
        "WarpChain.step (fused, P)": lambda: chain.step(q, qd, actions, joint_f),
        "WarpChain.step (P, plant: 34 effects)": lambda: plant_chain.step(q, qd, actions, joint_f),
    }


def time_eager(fn: Callable[[], Any], device: str, repeats: int, min_block_s: float) -> float:
    """Median seconds per call of back-to-back eager calls (each block synchronised)."""
    fn()
    wp.synchronize_device(device)
    calls = 1
    while True:  # grow the block until it lasts min_block_s
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        wp.synchronize_device(device)
        dt = time.perf_counter() - t0
        if dt >= min_block_s or calls >= 1 << 16:
            break
        calls *= 2
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        wp.synchronize_device(device)
        samples.append((time.perf_counter() - t0) / calls)
    return statistics.median(samples)


def time_graph(fn: Callable[[], Any], device: str, repeats: int, min_block_s: float,
               calls_per_graph: int = 50) -> float:
    """Median seconds per call when ``calls_per_graph`` calls are replayed from one captured graph."""
    fn()  # warm-up outside the capture (module load)
    wp.synchronize_device(device)
    with wp.ScopedCapture(device=device) as capture:
        for _ in range(calls_per_graph):
            fn()
    graph = capture.graph
    wp.capture_launch(graph)
    wp.synchronize_device(device)
    launches = 1
    while True:
        t0 = time.perf_counter()
        for _ in range(launches):
            wp.capture_launch(graph)
        wp.synchronize_device(device)
        dt = time.perf_counter() - t0
        if dt >= min_block_s or launches >= 1 << 14:
            break
        launches *= 2
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(launches):
            wp.capture_launch(graph)
        wp.synchronize_device(device)
        samples.append((time.perf_counter() - t0) / (launches * calls_per_graph))
    return statistics.median(samples)


def main(argv: list[str] | None = None) -> int:
    from legged_tendon.utils.warp_log import quiet_warp

    quiet_warp()  # Warp at warnings: no banner, no module-load lines
    ap = OneLineParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu", help="Warp device: cpu or cuda:N")
    ap.add_argument("--envs", type=int, nargs="+", default=[4096, 16384], help="numbers of environments")
    ap.add_argument("--repeats", type=int, default=5, help="timed blocks per measurement (median reported)")
    ap.add_argument("--min-block", type=float, default=0.05, help="minimum duration of one timed block, s")
    ap.add_argument("--graph", action="store_true", help="also time graph replay on the CPU (always on CUDA)")
    ap.add_argument("--no-graph", action="store_true", help="skip graph replay timing on CUDA")
    ap.add_argument("--only", default=None, help="time only kernels whose name contains this string")
    args = ap.parse_args(argv)
    if any(n < 1 for n in args.envs) or args.repeats < 1 or args.min_block <= 0:
        ap.error("--envs and --repeats must be >= 1 and --min-block > 0")
    wp.init()
    try:
        dev = wp.get_device(args.device)
    except (RuntimeError, ValueError) as exc:
        ap.error(f"--device {args.device}: {exc}")
    graph = (dev.is_cuda and not args.no_graph) or (dev.is_cpu and args.graph)
    hw = dev.name if dev.is_cuda else cpu_name()
    print(f"# warp {wp.config.version}, device {dev.alias} ({hw}), python {platform.python_version()}")
    print(f"# command: python {' '.join(sys.argv)}")
    print(f"{'kernel':40s} {'envs':>6s} {'device':>7s} {'mode':>6s} {'us/call':>10s} {'ns/env':>8s}")
    t_start = time.perf_counter()
    for n in args.envs:
        calls = make_calls(n, dev.alias)
        for name, fn in calls.items():
            if args.only and args.only not in name:
                continue
            modes = [("eager", time_eager)] + ([("graph", time_graph)] if graph else [])
            for mode, timer in modes:
                s = timer(fn, dev.alias, args.repeats, args.min_block)
                print(f"{name:40s} {n:6d} {dev.alias:>7s} {mode:>6s} {s * 1e6:10.1f} {s * 1e9 / n:8.2f}", flush=True)
    print(f"# total {time.perf_counter() - t_start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
