"""Throughput benchmark: raw Newton physics vs the full env.step, time split, memory, host syncs, PPO.

    python legged_tendon/scripts/benchmark_env.py --device cuda:0 --envs 1024 4096 16384
    python legged_tendon/scripts/benchmark_env.py --device cuda:0 --envs 4096 --no_graph --compile off
    python legged_tendon/scripts/benchmark_env.py --device cpu --envs 16 64 --steps 20

Prints one table (env steps/s of raw physics and of env.step with zero / random actions, their
ratio, the time split of a step, GPU memory per env, host syncs per step, PPO training samples/s).
Warm-up steps (kernel compilation, graph capture) are excluded from every timing.
"""

from __future__ import annotations

import json
import os
import sys
import time
import warnings

from legged_tendon.utils.parser import OneLineParser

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


def raw_physics_rate(env, steps: int, moving: bool = False) -> float:
    """Seconds per control step of plain Newton: the same biped, solver settings and substeps in
    separate worlds under Newton's own implicit joint PD (no actuator chain, no env code), graph-captured
    like the env's physics. ``moving``: a new random PD target every control step (default pose + the
    env's action scale x the benchmark's random actions, 0.5 N(0, 1)), so the solver meets the contact
    and motion load of env.step with random actions; otherwise the robot stands."""
    import torch
    import warp as wp

    from legged_tendon.sim.world import RobotWorlds

    w = env.worlds
    raw = RobotWorlds(env.setup.mjcf_path, env.num_envs, env.setup.default_q, env.base_init_height, w.settings,
                      env.wp_device, tuple(env.cfg.asset.foot_bodies), builtin_pd=(300.0, 6.0))
    for _ in range(10):  # settle on the ground, compile
        raw.step(None)
    graph = None
    if env.graph is not None:
        with wp.ScopedCapture(device=env.wp_device) as cap:
            raw.step(None)
        graph = cap.graph
    step = (lambda: wp.capture_launch(graph)) if graph is not None else (lambda: raw.step(None))
    fn = step
    if moving:
        target = wp.to_torch(raw.control.joint_target_q).view(env.num_envs, raw.coords)[:, 7:]
        default = target.clone()
        scale = 0.5 * float(env.cfg.control.action_scale)

        def fn() -> None:
            torch.add(default, torch.randn_like(default), alpha=scale, out=target)
            step()
    sec = _rate(fn, env, steps)
    z = float(raw.joint_q.numpy()[:, 2].mean())
    if z < 0.6:
        print(f"[bench] warning: raw-physics robot fell (mean base height {z:.2f} m)", file=sys.stderr)
    return sec


STAGES = ("check", "eager", "ppo", "effects")  # the optional stages of one size, in the order they run


def bench_size(task: str, n: int, device: str, steps: int, ppo_iters: int, compile_post: bool | str = "auto",
               graph: bool = True, check_steps: int = 20, effects_file: str | None = None,
               skip: frozenset[str] = frozenset(), on_update=None) -> dict:
    """One row of the table. The headline (raw physics, env.step, time split, chain, syncs, memory) comes
    first; then, unless in ``skip`` (see ``STAGES``): the effects' step rate, the optimised-vs-reference
    check, the eager step and PPO. ``on_update(row)`` is called after every stage (the caller keeps partial
    rows: a benchmark cut short still has its headline), and a progress line with the stage's wall time goes
    to stderr."""
    import torch
    import warp as wp

    from legged_tendon.envs.consistency import compare_envs, default_tol, pair_overrides
    from legged_tendon.envs.registry import make_env
    from legged_tendon.scripts.profile_step import kernel_table, phase_split

    import gc

    t_stage = [time.perf_counter()]

    def done(stage: str) -> None:
        now = time.perf_counter()
        print(f"[bench] {n} envs: {stage} ({now - t_stage[0]:.1f} s)", file=sys.stderr, flush=True)
        t_stage[0] = now
        if on_update is not None:
            on_update(r)

    gc.collect()  # the previous size's envs go before the memory baseline is read
    mem0 = torch.cuda.memory_allocated() if device.startswith("cuda") else 0
    wp_mem0 = wp.get_mempool_used_mem_current(device) if device.startswith("cuda") else 0
    over = {"env.num_envs": n, "domain_rand.push_robots": False, "sim.compile_post_physics": compile_post,
            "sim.graph_post_physics": graph}
    t0 = time.perf_counter()
    env, _ = make_env(task, over, device=device)
    build_s = time.perf_counter() - t0
    zeros = torch.zeros(n, env.num_actions, device=device)
    na = env.num_actions
    rand = lambda: 0.5 * torch.randn(n, na, device=device)
    w = env.worlds
    r = {"envs": n, "device": device, "build_s": build_s, "post_graph": env.post_graph is not None,
         "compiled": env.post_compiled}
    done("env built")
    r["raw_s"] = raw_physics_rate(env, steps)
    r["raw_moving_s"] = raw_physics_rate(env, steps, moving=True)
    env.reset()
    r["step_zero_s"] = _rate(lambda: env.step(zeros), env, steps)
    env.reset()
    r["step_rand_s"] = _rate(lambda: env.step(rand()), env, steps)
    r["phases_s"] = phase_split(env, steps)   # consecutive phases of env.step: they add up to the step
    if device.startswith("cuda"):
        by_kind, _, _ = kernel_table(env, min(steps, 20))
        r["chain_s"] = by_kind.get("actuator chain", 0.0)
    else:
        ch = env.chain
        r["chain_s"] = _rate(lambda: ch.step(w.q, w.qd, ch.delayed_actions, w.joint_f), env, steps) * \
            env.cfg.control.decimation
    r["host_syncs_per_step"] = count_host_syncs(env, zeros)
    if device.startswith("cuda"):
        used = torch.cuda.memory_allocated() - mem0 + wp.get_mempool_used_mem_current(device) - wp_mem0
        r["gpu_mem_per_env_kb"] = used / n / 1024
    else:
        r["gpu_mem_per_env_kb"] = float("nan")
    r["ppo_samples_s"] = float("nan")
    done("raw physics, env.step, time split, chain, syncs, memory")
    if effects_file and "effects" not in skip:  # the same step with an actuator file's effects simulated
        fx, _ = make_env(task, {**over, "actuator.file": effects_file}, device=device)
        fx.reset()
        r["effects_file"], r["effects_count"] = effects_file, len(fx.chain.spec.effects)
        r["step_rand_effects_s"] = _rate(lambda: fx.step(rand()), fx, steps)
        env.reset()
        r["step_rand_s_beside_effects"] = _rate(lambda: env.step(rand()), env, steps)  # nominal, same moment
        del fx
        done(f"env.step with the effects of {effects_file}")
    if (r["post_graph"] or r["compiled"]) and "check" not in skip:
        # the optimised step must compute what the eager one computes; compared in MuJoCo-Warp's
        # deterministic mode: in the default mode two identical runs differ
        fast_over, ref_over = pair_overrides("optimised", r["post_graph"], compile_post)
        det = {**over, "sim.deterministic": True}
        fast, _ = make_env(task, {**det, **fast_over}, device=device)
        ref, _ = make_env(task, {**det, **ref_over}, device=device)
        d = compare_envs(fast, ref, steps=check_steps)
        r["check"] = d.format()
        r["check_obs_diff"], r["check_done_mismatch"] = d.obs, d.dones
        r["check_tol"] = default_tol(fast.post_graph is not None, fast.post_compiled)
        del fast, ref
        done("optimised step checked against its reference")
    if (r["post_graph"] or r["compiled"]) and "eager" not in skip:
        ref, _ = make_env(task, {**over, "sim.graph_post_physics": False, "sim.compile_post_physics": False},
                          device=device)
        r["step_rand_eager_s"] = _rate(lambda: ref.step(rand()), ref, steps)
        del ref
        done("eager step")
    if "ppo" not in skip and ppo_iters > 0:
        r["ppo_samples_s"] = _ppo_rate(env, task, device, ppo_iters)
        done("PPO")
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
    """One line per env count. raw phys/s: plain Newton, robot standing; rawM /s: plain Newton under
    random PD targets (the motion load of random actions); step0 / stepR: env.step with zero / random
    actions; ratio, ratioM: stepR against raw and rawM. The phase shares (pre / physics / post / outputs)
    add up to 100 % of a random-action step, chain% is the actuator chain's GPU kernel time in that step."""
    hdr = (f"{'device':<8} {'envs':>6} {'raw phys/s':>11} {'rawM /s':>10} {'step0 /s':>10} {'stepR /s':>10} "
           f"{'ratio':>6} {'ratioM':>6} "
           f"{'pre%':>5} {'phys%':>6} {'post%':>6} {'out%':>5} {'chain%':>6} {'KB/env':>7} {'syncs':>5} "
           f"{'PPO samp/s':>11}")
    out = [hdr]
    for r in rows:
        n = r["envs"]
        ph = r["phases_s"]
        tot = sum(ph.values())
        pct = lambda k: 100.0 * ph.get(k, 0.0) / tot
        moving = r.get("raw_moving_s", float("nan"))
        out.append(f"{r['device']:<8} {n:>6} {n / r['raw_s']:>11.0f} {n / moving:>10.0f} {n / r['step_zero_s']:>10.0f} "
                   f"{n / r['step_rand_s']:>10.0f} {r['raw_s'] / r['step_rand_s']:>6.2f} "
                   f"{moving / r['step_rand_s']:>6.2f} {pct('pre'):>5.1f} "
                   f"{pct('physics'):>6.1f} {pct('post'):>6.1f} {pct('outputs'):>5.1f} "
                   f"{100.0 * r['chain_s'] / tot:>6.2f} {r['gpu_mem_per_env_kb']:>7.1f} "
                   f"{r['host_syncs_per_step']:>5.1f} {r['ppo_samples_s']:>11.0f}")
    for r in rows:
        if "step_rand_effects_s" in r:
            out.append(f"{r['device']} {r['envs']}: env.step (random actions) with {r['effects_file']} "
                       f"({r['effects_count']} effects simulated) {r['envs'] / r['step_rand_effects_s']:.0f} steps/s = "
                       f"{r.get('step_rand_s_beside_effects', r['step_rand_s']) / r['step_rand_effects_s']:.3f} x the "
                       "nominal chain's (timed one after the other)")
    for r in rows:
        opt = ("graph" if r["post_graph"] else "") + (" + compile" if r["compiled"] else "")
        if "step_rand_eager_s" in r:
            out.append(f"{r['device']} {r['envs']}: eager env.step (random actions) {r['envs'] / r['step_rand_eager_s']:.0f}"
                       " steps/s (no graph, no compile)")
        if "check" in r:
            out.append(f"{r['device']} {r['envs']}: {opt.strip()} vs {'no graph' if r['post_graph'] else 'eager'} from "
                       f"construction (deterministic solver): {r['check']}")
    return "\n".join(out)


def check_failures(rows: list[dict], tol: float | None = None) -> list[str]:
    """Sizes whose optimised step differs from its reference beyond ``tol`` (default: each row's own
    ``check_tol``) or in any done flag."""
    out = []
    for r in rows:
        if "check" not in r:
            continue
        t = tol if tol is not None else r.get("check_tol", 1e-5)
        if r["check_obs_diff"] > t or r["check_done_mismatch"] > 0:
            out.append(f"{r['device']} {r['envs']} envs: max |obs diff| {r['check_obs_diff']:.2e} (allowed {t:.0e}), "
                       f"{r['check_done_mismatch']} done mismatches")
    return out


def main(argv: list[str] | None = None) -> int:
    from legged_tendon.utils.warp_log import quiet_warp

    quiet_warp()  # Warp at warnings: no banner, no module-load lines
    ap = OneLineParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="biped_jump")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--envs", type=int, nargs="+", default=[16, 64])
    ap.add_argument("--steps", type=int, default=50, help="timed steps per measurement")
    ap.add_argument("--ppo_iters", type=int, default=2, help="timed PPO iterations (0 to skip)")
    ap.add_argument("--json", default=None, help="also write the rows as JSON here")
    ap.add_argument("--compile", choices=["auto", "on", "off"], default="auto",
                    help="torch.compile the post-physics step (default auto: on CUDA)")
    ap.add_argument("--no_graph", action="store_true",
                    help="run the post-physics step without its torch CUDA graph (captured by default on CUDA)")
    ap.add_argument("--effects", default=None, metavar="FILE",
                    help="also time env.step with this actuator file's effects simulated (e.g. plant_hidden_effects.toml)")
    ap.add_argument("--skip", nargs="+", default=[], choices=STAGES, metavar="STAGE",
                    help=f"leave out optional stages of each size ({', '.join(STAGES)}): e.g. the check when "
                         "check_step.py ran, for a shorter run")
    ap.add_argument("--tol", type=float, default=None,
                    help="allowed max |obs diff| of the optimised step against its reference (default 1e-5 for graph vs no "
                         "graph, 1e-3 for compiled vs eager); beyond it "
                         "the benchmark exits 1")
    args = ap.parse_args(argv)
    if any(n < 1 for n in args.envs) or args.steps < 1:
        ap.error("--envs and --steps must be >= 1")
    rows: list[dict] = []

    def keep(row: dict) -> None:  # the rows so far, the current one partial: a run cut short keeps them
        if args.json:
            with open(args.json + ".tmp", "w") as f:
                json.dump(rows[:-1] + [dict(row)], f, indent=2)
            os.replace(args.json + ".tmp", args.json)

    for n in args.envs:
        print(f"[bench] {args.task} envs={n} device={args.device} ...", file=sys.stderr, flush=True)
        rows.append({})
        rows[-1] = bench_size(args.task, n, args.device, args.steps, args.ppo_iters,
                              {"auto": "auto", "on": True, "off": False}[args.compile], not args.no_graph,
                              effects_file=args.effects, skip=frozenset(args.skip), on_update=keep)
        keep(rows[-1])
        print(format_table(rows[-1:]), flush=True)  # each size as soon as it is measured
    print(format_table(rows))
    if bad := check_failures(rows, args.tol):
        print("[bench] FAILED: the optimised env.step differs from the eager step: " + "; ".join(bad), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
