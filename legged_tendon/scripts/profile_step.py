"""Where the time of one env.step goes: CUDA-event split of its phases and a kernel table.

    python legged_tendon/scripts/profile_step.py --device cuda:0 --envs 4096 16384
    python legged_tendon/scripts/profile_step.py --device cuda:0 --envs 4096 --no_graph --compile off

1. Phase split: CUDA events (perf_counter + synchronisation on the CPU) between the phases that
   ``env.step`` runs (``env.step_phases``: pre-physics, physics graph, post-physics, output copies).
   The phases are consecutive on one stream, so their times add up to the measured step.
2. Kernel table (CUDA only): torch's profiler (CUPTI) over the same steps; GPU time per step by kind
   of kernel (actuator chain, Newton/MuJoCo-Warp physics, torch eager, torch compiled, copies) and
   the heaviest kernels, with launches per step.
Random actions (0.5 * N(0, 1)); warm-up steps are not timed.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections import defaultdict

from legged_tendon.utils.parser import OneLineParser

os.environ.setdefault("GIT_PYTHON_REFRESH", "quiet")
os.environ.setdefault("MUJOCO_GL", "disable")

KINDS = ("actuator chain", "physics (Newton / MuJoCo-Warp)", "env Warp kernels", "torch eager", "torch compiled",
         "memcpy / memset")


def kernel_kind(name: str) -> str:
    """Kind of a GPU kernel by its name."""
    low = name.lower()
    if "actuator_chain" in low:
        return "actuator chain"
    if "memcpy" in low or "memset" in low:
        return "memcpy / memset"
    if low.startswith("triton") or "triton_" in low:
        return "torch compiled"
    if "at::" in name or "at_cuda_detail" in name or "cub::" in name or "elementwise" in low:
        return "torch eager"
    if "_zero_rows_kernel" in low or "_foot_z_kernel" in low:
        return "env Warp kernels"
    return "physics (Newton / MuJoCo-Warp)"


def phase_split(env, steps: int) -> dict[str, float]:
    """Mean seconds per step of each phase of env.step (random actions)."""
    import torch

    cuda = env.device.startswith("cuda")
    acts = [0.5 * torch.randn(env.num_envs, env.num_actions, device=env.device) for _ in range(steps)]
    names = [nm for nm, _ in env.step_phases(acts[0])]
    tot = defaultdict(float)
    if cuda:
        marks = [[torch.cuda.Event(enable_timing=True) for _ in range(len(names) + 1)] for _ in range(steps)]
        torch.cuda.synchronize()
        for k in range(steps):
            marks[k][0].record()
            for i, (_, fn) in enumerate(env.step_phases(acts[k])):
                fn()
                marks[k][i + 1].record()
        torch.cuda.synchronize()
        for k in range(steps):
            for i, nm in enumerate(names):
                tot[nm] += marks[k][i].elapsed_time(marks[k][i + 1]) / 1e3
    else:
        for k in range(steps):
            for nm, fn in env.step_phases(acts[k]):
                t = time.perf_counter()
                fn()
                tot[nm] += time.perf_counter() - t
    return {nm: tot[nm] / steps for nm in names}


def kernel_table(env, steps: int) -> tuple[dict[str, float], dict[str, int], list[tuple[str, float, float]]]:
    """(GPU s per step by kind, launches per step by kind, [(kernel, us per step, launches per step)])."""
    import torch
    from torch.autograd import DeviceType
    from torch.profiler import ProfilerActivity, profile

    a = 0.5 * torch.randn(env.num_envs, env.num_actions, device=env.device)
    torch.cuda.synchronize()
    with profile(activities=[ProfilerActivity.CPU, ProfilerActivity.CUDA]) as prof:
        for _ in range(steps):
            env.step(a)
        torch.cuda.synchronize()
    by_kind, count_kind = defaultdict(float), defaultdict(int)
    by_name, count_name = defaultdict(float), defaultdict(int)
    for e in prof.events():
        if e.device_type != DeviceType.CUDA:
            continue
        us = e.time_range.elapsed_us()
        k = kernel_kind(e.name)
        by_kind[k] += us / 1e6 / steps
        count_kind[k] += 1
        by_name[e.name] += us / steps
        count_name[e.name] += 1
    top = sorted(((n, t, count_name[n] / steps) for n, t in by_name.items()), key=lambda r: -r[1])[:12]
    return dict(by_kind), {k: v // steps for k, v in count_kind.items()}, top


def profile_size(task: str, n: int, device: str, steps: int, compile_post: bool | str, graph: bool = True) -> dict:
    import torch

    from legged_tendon.envs.registry import make_env

    env, _ = make_env(task, {"env.num_envs": n, "domain_rand.push_robots": False,
                             "sim.compile_post_physics": compile_post, "sim.graph_post_physics": graph},
                      device=device)
    a = 0.5 * torch.randn(n, env.num_actions, device=device)
    for _ in range(10):  # warm-up
        env.step(a)
    r: dict = {"envs": n, "device": device, "compiled": env.post_compiled,
               "post_graph": env.post_graph is not None}
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(a)
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    r["step_s"] = (time.perf_counter() - t0) / steps
    r["phases_s"] = phase_split(env, steps)
    if device.startswith("cuda"):
        r["gpu_s_by_kind"], r["launches_by_kind"], r["top_kernels"] = kernel_table(env, min(steps, 20))
    return r


def format_report(r: dict) -> str:
    tot = sum(r["phases_s"].values())
    lines = [f"== {r['device']} {r['envs']} envs (post-physics graph {'on' if r['post_graph'] else 'off'}, "
             f"compiled {'yes' if r['compiled'] else 'no'}): env.step {r['step_s'] * 1e3:.3f} ms "
             f"({r['envs'] / r['step_s'] / 1e6:.2f} M env-steps/s)",
             f"{'phase':<10} {'ms':>8} {'%':>6}"]
    for nm, s in r["phases_s"].items():
        lines.append(f"{nm:<10} {s * 1e3:>8.3f} {100 * s / tot:>6.1f}")
    lines.append(f"{'sum':<10} {tot * 1e3:>8.3f} {100.0:>6.1f}")
    if "gpu_s_by_kind" in r:
        gpu = sum(r["gpu_s_by_kind"].values())
        lines.append(f"{'GPU kernels by kind':<34} {'ms/step':>8} {'% step':>7} {'launches':>9}")
        for k in KINDS:
            s = r["gpu_s_by_kind"].get(k, 0.0)
            lines.append(f"{k:<34} {s * 1e3:>8.3f} {100 * s / r['step_s']:>7.1f} {r['launches_by_kind'].get(k, 0):>9}")
        lines.append(f"{'all kernels (busy GPU time)':<34} {gpu * 1e3:>8.3f} {100 * gpu / r['step_s']:>7.1f} "
                     f"{sum(r['launches_by_kind'].values()):>9}")
        lines.append("heaviest kernels (us/step, launches/step):")
        for name, us, c in r["top_kernels"]:
            lines.append(f"  {us:>8.1f} {c:>5.0f}  {name[:110]}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from legged_tendon.utils.warp_log import quiet_warp

    quiet_warp()  # Warp at warnings: no banner, no module-load lines
    ap = OneLineParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="biped_jump")
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--envs", type=int, nargs="+", default=[4096])
    ap.add_argument("--steps", type=int, default=50, help="timed steps (default 50)")
    ap.add_argument("--compile", choices=["auto", "on", "off"], default="auto",
                    help="torch.compile the post-physics step (default auto: on CUDA)")
    ap.add_argument("--no_graph", action="store_true",
                    help="run the post-physics step without its torch CUDA graph (captured by default on CUDA)")
    ap.add_argument("--json", default=None, help="also write the results as JSON here")
    args = ap.parse_args(argv)
    if any(n < 1 for n in args.envs) or args.steps < 1:
        ap.error("--envs and --steps must be >= 1")
    rows = []
    for n in args.envs:
        rows.append(profile_size(args.task, n, args.device, args.steps,
                                 {"auto": "auto", "on": True, "off": False}[args.compile], not args.no_graph))
        print(format_report(rows[-1]), flush=True)
        if args.json:
            with open(args.json, "w") as f:
                json.dump(rows, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
