"""Throughput benchmark: raw Newton physics vs the full env.step, time split, memory, host syncs, PPO.

    python legged_tendon/scripts/benchmark_env.py --device cuda:0 --envs 1024 4096 16384
    python legged_tendon/scripts/benchmark_env.py --device cpu --envs 16 64 --steps 20

Prints one table (env steps/s of raw physics and of env.step with zero / random actions, their
ratio, the time split of a step, GPU memory per env, host syncs per step, PPO training samples/s).
Warm-up steps (kernel compilation, graph capture) are excluded from every timing.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings

os.environ.setdefault("GIT_PYTHON_REFRESH", "quiet")
os.environ.setdefault("MUJOCO_GL", "disable")


def _sync(env) -> None:
    import torch
    import warp as wp

    wp.synchronize_device(env.wp_device)
    if env.device.startswith("cuda"):
        torch.cuda.synchronize()


def _rate(fn, env, steps: int) -> float:
    """Seconds per call of fn (after one warm-up call)."""
    fn()
    _sync(env)
    t = time.perf_counter()
    for _ in range(steps):
        fn()
    _sync(env)
    return (time.perf_counter() - t) / steps


def count_host_syncs(env, actions, steps: int = 5) -> float:
    """Synchronising torch calls per env.step (torch's sync debug mode; CUDA only, else nan)."""
    import torch

    if not env.device.startswith("cuda"):
        return float("nan")
    torch.cuda.set_sync_debug_mode("warn")
    try:
        with warnings.catch_warnings(record=True) as rec:
            warnings.simplefilter("always")
            for _ in range(steps):
                env.step(actions)
        return sum("synchroniz" in str(w.message) for w in rec) / steps
    finally:
        torch.cuda.set_sync_debug_mode(0)


def graph_vs_eager(env, steps: int = 5) -> float:
    """Max |obs difference| after ``steps`` identical steps with and without the post-physics graph."""
    import torch

    if env.post_graph is None:
        return float("nan")
    snap = env._snapshot()
    gen = env.generator.get_state()
    hist, ptr, counter = env.action_hist.clone(), env._hist_ptr, env.common_step_counter
    acts = [0.3 * torch.ones(env.num_envs, env.num_actions, device=env.device) * (k % 3 - 1) for k in range(steps)]
    outs = []
    graph = env.post_graph
    for mode in ("graph", "eager"):
        env._restore(snap)
        env.generator.set_state(gen)
        env.action_hist.copy_(hist)
        env._hist_ptr, env.common_step_counter = ptr, counter
        env.post_graph = graph if mode == "graph" else None
        for a in acts:
            env.step(a)
        outs.append(env.obs_buf["critic"].clone())
    env.post_graph = graph
    return float((outs[0] - outs[1]).abs().max())


def raw_physics_rate(env, steps: int) -> float:
    """Seconds per control step of plain Newton: the same biped, solver settings and substeps in
    separate worlds, standing under Newton's own implicit joint PD (no actuator chain, no env code),
    graph-captured like the env's physics."""
    import warp as wp

    from legged_tendon.sim.world import RobotWorlds

    w = env.worlds
    raw = RobotWorlds(env.mjcf_path, env.num_envs, env.default_dof_pos_np, env.base_init_height, w.settings,
                      env.wp_device, tuple(env.cfg.asset.foot_bodies), builtin_pd=(300.0, 6.0))
    for _ in range(10):  # settle on the ground, compile
        raw.step(None)
    graph = None
    if env.graph is not None:
        with wp.ScopedCapture(device=env.wp_device) as cap:
            raw.step(None)
        graph = cap.graph
    fn = (lambda: wp.capture_launch(graph)) if graph is not None else (lambda: raw.step(None))
    sec = _rate(fn, env, steps)
    z = float(raw.joint_q.numpy()[:, 2].mean())
    if z < 0.6:
        print(f"[bench] warning: raw-physics robot fell (mean base height {z:.2f} m)", file=sys.stderr)
    return sec


def bench_size(task: str, n: int, device: str, steps: int, ppo_iters: int) -> dict:
    import torch
    import warp as wp

    from legged_tendon.envs.registry import make_env

    mem0 = torch.cuda.memory_allocated() if device.startswith("cuda") else 0
    wp_mem0 = wp.get_mempool_used_mem_current(device) if device.startswith("cuda") else 0
    t0 = time.perf_counter()
    env, _ = make_env(task, {"env.num_envs": n, "domain_rand.push_robots": False}, device=device)
    build_s = time.perf_counter() - t0
    zeros = torch.zeros(n, env.num_actions, device=device)
    rand = lambda: 0.5 * torch.randn(n, env.num_actions, device=device)
    w = env.worlds
    r = {"envs": n, "device": device, "build_s": build_s}
    r["raw_s"] = raw_physics_rate(env, steps)
    env.reset()
    r["step_zero_s"] = _rate(lambda: env.step(zeros), env, steps)
    env.reset()
    r["step_rand_s"] = _rate(lambda: env.step(rand()), env, steps)
    r["post_graph"] = env.post_graph is not None
    if env.post_graph is not None:
        graph = env.post_graph
        env.post_graph = None
        env.reset()
        r["step_zero_eager_s"] = _rate(lambda: env.step(zeros), env, steps)
        env.post_graph = graph
        r["graph_vs_eager_obs_diff"] = graph_vs_eager(env)
    # split of one step
    ch = env.chain
    chain_call = lambda: ch.step(w.q, w.qd, env.chain_actions_wp, w.joint_f)
    r["chain_s"] = _rate(chain_call, env, steps) * env.cfg.control.decimation
    r["physics_s"] = _rate(env.simulate, env, steps)
    r["obs_rew_s"] = _rate(lambda: (env._update_state(), env._check_termination(), env._compute_reward(),
                                    env._compute_observations()), env, steps)
    none = torch.zeros(n, dtype=torch.bool, device=device)
    r["reset_s"] = _rate(lambda: env._reset_envs(none), env, steps)
    r["host_syncs_per_step"] = count_host_syncs(env, zeros)
    if device.startswith("cuda"):
        used = torch.cuda.memory_allocated() - mem0 + wp.get_mempool_used_mem_current(device) - wp_mem0
        r["gpu_mem_per_env_kb"] = used / n / 1024
    else:
        r["gpu_mem_per_env_kb"] = float("nan")
    r["ppo_samples_s"] = _ppo_rate(env, task, device, ppo_iters)
    return r


def _ppo_rate(env, task: str, device: str, iters: int) -> float:
    """Training samples/s of rsl_rl's OnPolicyRunner (collection + PPO update), no logging."""
    if iters <= 0:
        return float("nan")
    from legged_tendon.envs.base.legged_robot_config import runner_dict
    from legged_tendon.envs.registry import make_train_cfg
    from legged_tendon.rl.runner import Runner

    cfg = runner_dict(make_train_cfg(task))
    runner = Runner(env, cfg, log_dir=None, device=device)
    runner.learn(1)  # warm-up
    _sync(env)
    t = time.perf_counter()
    runner.learn(iters)
    _sync(env)
    return iters * cfg["num_steps_per_env"] * env.num_envs / (time.perf_counter() - t)


def format_table(rows: list[dict]) -> str:
    hdr = (f"{'device':<8} {'envs':>6} {'raw phys/s':>11} {'step0 /s':>10} {'stepR /s':>10} {'ratio':>6} "
           f"{'phys%':>6} {'chain%':>6} {'obs+rew%':>8} {'reset%':>6} {'KB/env':>7} {'syncs':>5} {'PPO samp/s':>11}")
    out = [hdr]
    for r in rows:
        n = r["envs"]
        tot = r["step_zero_s"]
        pct = lambda k: 100.0 * r[k] / tot
        out.append(f"{r['device']:<8} {n:>6} {n / r['raw_s']:>11.0f} {n / r['step_zero_s']:>10.0f} "
                   f"{n / r['step_rand_s']:>10.0f} {r['raw_s'] / r['step_zero_s']:>6.2f} {pct('physics_s'):>6.1f} "
                   f"{pct('chain_s'):>6.2f} {pct('obs_rew_s'):>8.1f} {pct('reset_s'):>6.1f} "
                   f"{r['gpu_mem_per_env_kb']:>7.1f} {r['host_syncs_per_step']:>5.1f} {r['ppo_samples_s']:>11.0f}")
    for r in rows:
        if r.get("post_graph"):
            out.append(f"{r['device']} {r['envs']}: env.step without the post-physics CUDA graph "
                       f"{r['envs'] / r['step_zero_eager_s']:.0f} steps/s; graph-vs-eager max |obs diff| "
                       f"{r['graph_vs_eager_obs_diff']:.2e}")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="biped_jump")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--envs", type=int, nargs="+", default=[16, 64])
    ap.add_argument("--steps", type=int, default=50, help="timed steps per measurement")
    ap.add_argument("--ppo_iters", type=int, default=2, help="timed PPO iterations (0 to skip)")
    ap.add_argument("--json", default=None, help="also write the rows as JSON here")
    args = ap.parse_args(argv)
    if any(n < 1 for n in args.envs) or args.steps < 1:
        ap.error("--envs and --steps must be >= 1")
    rows = []
    for n in args.envs:
        print(f"[bench] {args.task} envs={n} device={args.device} ...", file=sys.stderr, flush=True)
        rows.append(bench_size(args.task, n, args.device, args.steps, args.ppo_iters))
        print(format_table(rows[-1:]), flush=True)  # each size as soon as it is measured
        if args.json:
            with open(args.json, "w") as f:
                json.dump(rows, f, indent=2)
    print(format_table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
