"""Time to a jumping policy: wall-clock from launch to the first checkpoint that jumps.

    python legged_tendon/scripts/benchmark_time_to_jump.py --device cuda:0 --num_envs 4096 --max_time_s 120
    python legged_tendon/scripts/benchmark_time_to_jump.py --evaluate <run folder> --device cpu

Trains ``--task`` (a checkpoint every ``--save_interval`` iterations), then evaluates every checkpoint
in order on the nominal robot (``--eval_envs`` envs, ``--eval_seconds`` s, no noise or pushes) and
prints one line per checkpoint: seconds from launch (the checkpoint file's write time minus the
process start), iteration, apex height gain, landing success. The answer is the first checkpoint with
apex gain >= ``--apex`` m and landing success >= ``--landing``. ``--evaluate RUN`` skips training and
evaluates an existing run whose ``time_to_jump.json`` holds the launch time; ``--no_eval`` trains and
stops there (the evaluation then runs later, elsewhere or beside other work: it is not timed).
"""

from __future__ import annotations

import time

LAUNCH = time.time()  # before the heavy imports: they are part of the time to a policy

import json  # noqa: E402
import os  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

from legged_tendon.utils.parser import OneLineParser

os.environ.setdefault("GIT_PYTHON_REFRESH", "quiet")
os.environ.setdefault("MUJOCO_GL", "disable")


def checkpoints(run_dir: Path) -> list[tuple[int, Path]]:
    """(iteration, path) of every model_<it>.pt in ``run_dir``, by iteration."""
    out = []
    for p in run_dir.glob("model_*.pt"):
        stem = p.stem[6:]
        if stem.isdigit():
            out.append((int(stem), p))
    return sorted(out)


def evaluate_run(task: str, run_dir: Path, launch: float, device: str, eval_envs: int, eval_seconds: float,
                 apex: float, landing: float) -> dict:
    """Evaluate every checkpoint of ``run_dir`` (one env, policies loaded in turn)."""
    from legged_tendon.envs.base.config import resolve
    from legged_tendon.envs.registry import get_task
    from legged_tendon.rl.metrics import jump_metrics
    from legged_tendon.rl.play import eval_overrides, load_policy
    from legged_tendon.rl.rollout import record

    t = get_task(task)
    env = t.env_class(resolve(t.env_cfg, eval_overrides(eval_envs, nominal=True)), device=device, seed=0)
    rows, first = [], None
    print(f"{'s from launch':>13} {'iteration':>9} {'apex gain m':>11} {'landing':>8}")
    for it, p in checkpoints(run_dir):
        env.reset()
        _, policy = load_policy(task, run_dir, p, env, device)
        m = jump_metrics(record(env, lambda obs: policy(obs), int(round(eval_seconds / env.dt))))
        row = {"iteration": it, "s_from_launch": p.stat().st_mtime - launch, "apex_gain": m["apex_gain"],
               "landing_success": m["landing_success"]}
        rows.append(row)
        ok = m["apex_gain"] >= apex and m["landing_success"] >= landing
        print(f"{row['s_from_launch']:>13.1f} {it:>9} {m['apex_gain']:>11.3f} {m['landing_success']:>8.2f}"
              + ("  <- first jumping checkpoint" if ok and first is None else ""), flush=True)
        if ok and first is None:
            first = row
    return {"checkpoints": rows, "first": first, "criterion": {"apex_gain_m": apex, "landing_success": landing}}


def main(argv: list[str] | None = None) -> int:
    from legged_tendon.utils.warp_log import quiet_warp

    quiet_warp()  # Warp at warnings: no banner, no module-load lines
    ap = OneLineParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="biped_jump")
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--num_envs", type=int, default=4096)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--max_iterations", type=int, default=400)
    ap.add_argument("--max_time_s", type=float, default=None, help="wall-clock budget of the training, s")
    ap.add_argument("--save_interval", type=int, default=10, help="iterations between checkpoints")
    ap.add_argument("--log_root", default=None, help="where the run folder goes (default logs/)")
    ap.add_argument("--eval_envs", type=int, default=64)
    ap.add_argument("--eval_seconds", type=float, default=10.0)
    ap.add_argument("--eval_device", default=None, help="device of the evaluation (default: --device)")
    ap.add_argument("--apex", type=float, default=0.15, help="apex height gain criterion, m")
    ap.add_argument("--landing", type=float, default=0.95, help="landing success criterion (0-1)")
    ap.add_argument("--compile", action="store_true", help="force torch.compile of the training env's post-physics step (default: on CUDA)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="config override of the training, repeatable: env.<key>=V or train.<key>=V, e.g. "
                         "env.sim.graph_post_physics=True")
    ap.add_argument("--evaluate", default=None, help="evaluate this existing run folder instead of training")
    ap.add_argument("--no_eval", action="store_true",
                    help="train only: record the launch time in <run>/time_to_jump.json for a later --evaluate RUN")
    ap.add_argument("--json", default=None, help="write the table as JSON here (default <run>/time_to_jump.json)")
    args = ap.parse_args(argv)
    if min(args.num_envs, args.max_iterations, args.save_interval, args.eval_envs) < 1 or args.eval_seconds <= 0:
        ap.error("--num_envs, --max_iterations, --save_interval, --eval_envs must be >= 1, --eval_seconds > 0")
    from legged_tendon.envs.base.config import ConfigError, resolve
    from legged_tendon.envs.registry import get_task, task_names
    from legged_tendon.utils.cli import parse_overrides

    if args.task not in task_names():
        ap.error(f"--task: unknown task {args.task!r} (registered: {', '.join(task_names())})")
    try:
        env_over, train_over = parse_overrides(args.set)
        if args.compile:
            env_over["sim.compile_post_physics"] = True
        train_over["runner.save_interval"] = args.save_interval
        resolve(get_task(args.task).env_cfg, env_over)  # unknown keys fail here, before anything is built
        resolve(get_task(args.task).train_cfg, train_over)
    except (ValueError, ConfigError) as exc:
        ap.error(f"--set: {exc}" if not str(exc).startswith("--set") else str(exc))
    if args.evaluate and args.no_eval:
        ap.error("--no_eval trains without evaluating; it cannot be combined with --evaluate")
    if args.evaluate:
        run_dir = Path(args.evaluate)
        meta_path = run_dir / "time_to_jump.json"
        if not meta_path.is_file():
            ap.error(f"--evaluate: {meta_path} not found (the training's launch time is stored there)")
        meta = json.loads(meta_path.read_text())
        launch = float(meta["launch_time"])
    else:
        from legged_tendon.rl.train import train_task

        run_dir = train_task(args.task, device=args.device, num_envs=args.num_envs, seed=args.seed,
                             iterations=args.max_iterations, run_name="ttj", max_time_s=args.max_time_s,
                             env_overrides=env_over, train_overrides=train_over,
                             log_root=Path(args.log_root) if args.log_root else None)
        launch = LAUNCH
        meta = {"launch_time": launch, "command": " ".join(sys.argv), "task": args.task, "num_envs": args.num_envs,
                "device": args.device, "trained_s": time.time() - launch}
        (run_dir / "time_to_jump.json").write_text(json.dumps(meta, indent=2))
        if args.no_eval:
            print(f"[time-to-jump] trained; evaluate with --evaluate {run_dir}")
            return 0
    res = evaluate_run(args.task, run_dir, launch, args.eval_device or args.device, args.eval_envs,
                       args.eval_seconds, args.apex, args.landing)
    meta.update(res)
    out = Path(args.json) if args.json else run_dir / "time_to_jump.json"
    out.write_text(json.dumps(meta, indent=2))
    f = res["first"]
    print(f"[time-to-jump] {args.task}: " + (f"{f['s_from_launch']:.1f} s from launch (iteration {f['iteration']}, "
          f"apex gain {f['apex_gain']:.3f} m, landing {f['landing_success']:.2f})" if f else
          f"no checkpoint met apex >= {args.apex} m and landing >= {args.landing}"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
