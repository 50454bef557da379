"""Check that the optimised env.step (post-physics CUDA graph, torch.compile) computes what the plain step computes.

    python legged_tendon/scripts/check_step.py --device cuda:0 --envs 1024 4096      # graph vs no graph
    python legged_tendon/scripts/check_step.py --device cuda:0 --envs 4096 --compile # compiled: graph vs no graph
    python legged_tendon/scripts/check_step.py --device cuda:0 --envs 4096 --compile --no_graph  # compile vs eager
    python legged_tendon/scripts/check_step.py --device cuda:0 --envs 1024 --pair eager --nondeterministic
    python legged_tendon/scripts/check_step.py --device cuda:0 --envs 256 --state 3   # which arrays differ
    python legged_tendon/scripts/check_step.py --device cpu --envs 8 --compile --no_graph

Builds the task twice from the same seed, steps both with the same random actions (episode counters set
near the time limit so resets happen), prints the largest difference per observation term and exits 1
when observations, rewards or dones differ beyond --tol.

The pairs (--pair): ``optimised`` (default) compares the fast env with the same env without its
post-physics graph (same compile setting, so the capture alone is checked; without a graph, the compiled
step against the plain eager one); ``eager`` compares two identical plain eager envs, the floor of what
two runs can agree on. Both envs run MuJoCo-Warp's deterministic mode (``sim.deterministic``) unless
--nondeterministic: on the GPU its contact slots otherwise come from atomic counters, and two identical
runs differ by rounding that contact dynamics amplify to whole contact flips within a few steps.
"""

from __future__ import annotations

import os
import sys

from legged_tendon.utils.parser import OneLineParser

os.environ.setdefault("GIT_PYTHON_REFRESH", "quiet")
os.environ.setdefault("MUJOCO_GL", "disable")


def check(task: str, n: int, device: str, steps: int, compile_post: bool, tol: float, extra: dict | None = None,
          state_steps: int = 0, graph: bool = True, pair: str = "optimised",
          deterministic: bool = True) -> tuple[bool, str]:
    """(passed, report) for one env size. ``extra``: env overrides for both envs; ``state_steps`` > 0 also
    prints, after each of the first that many steps, every device array that differs (envs, chain,
    Newton state, solver data)."""
    from legged_tendon.envs.consistency import compare_envs, pair_overrides, state_diff
    from legged_tendon.envs.registry import make_env

    base = {"env.num_envs": n, "domain_rand.push_robots": False, "sim.deterministic": deterministic, **(extra or {})}
    fast_over, ref_over = pair_overrides(pair, graph, compile_post)
    fast, _ = make_env(task, {**base, **fast_over}, device=device)
    ref, _ = make_env(task, {**base, **ref_over}, device=device)
    describe = lambda e: ("graph" if e.post_graph is not None else "no graph") + (" + compile" if e.post_compiled else "")
    what = f"{describe(fast)} vs {describe(ref)}, solver {'deterministic' if deterministic else 'default (atomic)'}" + \
        (f" {extra}" if extra else "")
    lines = []
    if state_steps:
        rows = state_diff(fast, ref)
        lines.append(f"  after construction: {len(rows)} arrays differ " + " ".join(f"{k}={v:.1e}" for k, v in rows))
        import torch

        for k in range(1, state_steps + 1):
            a = 0.3 * torch.ones(n, fast.num_actions, device=device) * (1 if k % 2 else -1)
            fast.step(a)
            ref.step(a)
            rows = state_diff(fast, ref)
            lines.append(f"  after step {k}: {len(rows)} arrays differ " + " ".join(f"{k2}={v:.1e}" for k2, v in rows))
        print("\n".join(lines), flush=True)
        return True, "(state diff only)"
    d = compare_envs(fast, ref, steps=steps, tol=tol)
    ok = d.ok(tol)
    return ok, f"{device} {n} envs, {what}: {'OK' if ok else 'MISMATCH'} - {d.format()}"


def main(argv: list[str] | None = None) -> int:
    from legged_tendon.utils.warp_log import quiet_warp

    quiet_warp()  # Warp at warnings: no banner, no module-load lines
    ap = OneLineParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="biped_jump")
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--envs", type=int, nargs="+", default=[1024])
    ap.add_argument("--steps", type=int, default=20, help="compared steps (default 20)")
    ap.add_argument("--compile", action="store_true", help="also torch.compile the post-physics step")
    ap.add_argument("--no_graph", action="store_true", help="check torch.compile alone (no CUDA graph)")
    ap.add_argument("--pair", choices=["optimised", "eager"], default="optimised",
                    help="optimised: the fast env against the same env without its graph (default); eager: two "
                         "identical plain envs (the run-to-run floor)")
    ap.add_argument("--nondeterministic", action="store_true",
                    help="run MuJoCo-Warp in its default (atomic, not reproducible) mode instead of sim.deterministic")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="env config override for both envs (repeatable), e.g. sim.graph_warp_resets=False")
    ap.add_argument("--state", type=int, default=0, metavar="K",
                    help="diagnose: print the device arrays that differ after each of the first K steps (constant "
                         "actions, all envs reset at the start)")
    ap.add_argument("--tol", type=float, default=None,
                    help="allowed max |difference| (default 1e-5; 1e-3 for compiled against eager, whose fused "
                         "kernels round differently and the contact dynamics amplify that)")
    args = ap.parse_args(argv)
    if any(n < 1 for n in args.envs) or args.steps < 1:
        ap.error("--envs and --steps must be >= 1")
    from legged_tendon.envs.consistency import default_tol

    tol = args.tol if args.tol is not None else default_tol(not args.no_graph, args.compile and args.pair == "optimised")
    import ast

    extra = {}
    for item in args.set:
        key, sep, raw = item.partition("=")
        if not sep:
            ap.error(f"--set {item!r}: expected KEY=VALUE")
        try:
            extra[key.strip()] = ast.literal_eval(raw.strip())
        except (ValueError, SyntaxError):
            extra[key.strip()] = raw.strip()
    failed = 0
    for n in args.envs:
        ok, text = check(args.task, n, args.device, args.steps, args.compile, tol, extra, args.state,
                         graph=not args.no_graph, pair=args.pair, deterministic=not args.nondeterministic)
        print(text, flush=True)
        failed += not ok
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
