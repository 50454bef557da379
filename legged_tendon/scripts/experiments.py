"""Reproduce the paper's comparisons in simulation and test transfer to a plant with hidden effects.

    python legged_tendon/scripts/experiments.py --device cuda:0                # full budget (GPU)
    python legged_tendon/scripts/experiments.py --smoke --out /tmp/exp         # tiny CPU budget (CI)
    python legged_tendon/scripts/experiments.py --device cuda:0 --close_loop   # + identify, retrain, gap
    python legged_tendon/scripts/experiments.py --device cuda:0 --jobs 3 --max_time_s 900  # 3 runs at once, 15 min each

Trains biped_jump, biped_jump_static and biped_jump_direct with the same budget and seeds,
evaluates each on its training model and on the plant, writes <out>/results.json, figures and a
Markdown report (docs/results.md for a full run). ``--close_loop`` adds rl.closed_loop for every
biped_jump policy (identify the plant with the workbench, retrain on the identified model, gap
before/after). ``--jobs N`` runs N (task, seed) units at once, each in its own process (same
results); ``--max_time_s`` stops each training after the iteration that passes that many seconds.
Each finished unit's result is kept in <out>/parts/ at once; ``--resume`` (same arguments, same --out)
skips the units found there and runs the rest, e.g. after an interruption.
Every argument error (a bad value, a --set key or reward name the task does not have, an --out or --report
path that cannot be written) is one line on stderr and exit status 2, before anything is trained.
"""

from __future__ import annotations

import os
import platform
import sys

os.environ.setdefault("GIT_PYTHON_REFRESH", "quiet")
os.environ.setdefault("MUJOCO_GL", "disable")


def main(argv: list[str] | None = None) -> int:
    from legged_tendon.utils.warp_log import quiet_warp

    quiet_warp()  # Warp at warnings: no banner, no module-load lines
    import ast
    import math
    import re
    from pathlib import Path

    import torch

    from legged_tendon.envs.base.config import ConfigError, resolve
    from legged_tendon.envs.registry import get_task
    from legged_tendon.rl.runs import CheckpointError
    from legged_tendon.studies.experiments import Budget, main_args, run_experiments, worker_from_args
    from legged_tendon.studies.jobs import UnitFailed, run_worker
    from legged_tendon.studies.results_report import write_report
    from legged_tendon.utils.cli import OneLineParser, check_task_config

    ap = OneLineParser(description=__doc__.splitlines()[0])
    main_args(ap)
    args = ap.parse_args(argv)

    def progress(m: str) -> None:
        print(m, file=sys.stderr, flush=True)

    if args.only is not None:  # worker mode of --jobs: one unit, its result into <out>/parts/
        try:
            b, out, task, seed = worker_from_args(args)
        except ValueError as exc:
            ap.error(str(exc))
        run_worker(b, out, task, seed, progress)
        return 0
    device = args.device or ("cuda:0" if torch.cuda.is_available() else "cpu")
    if device != "cpu" and not re.fullmatch(r"cuda(:\d+)?", device):
        ap.error(f"--device must be 'cpu' or 'cuda[:N]', got {device!r}")
    if device.startswith("cuda") and not torch.cuda.is_available():
        ap.error(f"--device {device}: CUDA is not available on this machine")
    if not math.isfinite(args.eval_seconds):
        ap.error(f"--eval_seconds must be a finite number > 0, got {args.eval_seconds}")
    if args.close_loop_iterations < 0 or args.close_loop_envs < 1:
        ap.error("--close_loop_iterations must be >= 0 and --close_loop_envs >= 1")
    if args.jobs < 1:
        ap.error(f"--jobs must be >= 1, got {args.jobs}")
    if args.max_time_s is not None and not args.max_time_s > 0:
        ap.error(f"--max_time_s must be > 0 seconds, got {args.max_time_s}")
    env_over = {}
    for item in args.set:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            ap.error(f"--set {item!r}: expected <section>.<key>=VALUE")
        try:
            env_over[key.strip()] = ast.literal_eval(raw.strip())
        except (ValueError, SyntaxError):
            env_over[key.strip()] = raw.strip()
    try:
        for name in ("biped_jump", "biped_jump_static", "biped_jump_direct"):  # every task trained
            check_task_config(get_task(name), resolve(get_task(name).env_cfg, env_over))
    except ConfigError as exc:
        ap.error(f"--set: {exc}")
    from legged_tendon import default_log_root

    out = Path(args.out) if args.out is not None else default_log_root() / "experiments"
    if out.exists() and not out.is_dir():
        ap.error(f"--out: {out} exists and is not a folder")
    if not out.exists() and not next((p for p in out.absolute().parents if p.exists()), out).is_dir():
        ap.error(f"--out: {out}: a parent is not a folder")
    if args.report is not None:
        rep = Path(args.report)
        if rep.is_dir():
            ap.error(f"--report: {rep} is a folder (expected a file name)")
        if not rep.parent.is_dir() and rep.parent.resolve() != out.resolve():
            ap.error(f"--report: {rep}: folder {rep.parent} does not exist")
    loop = {"env_overrides": env_over, "close_loop": args.close_loop, "close_loop_iterations": args.close_loop_iterations,
            "close_loop_envs": args.close_loop_envs, "max_time_s": args.max_time_s}
    if args.smoke:
        b = Budget(iterations=2, num_envs=4, seeds=(1,), eval_envs=2, eval_seconds=2.0, device=device,
                   **{**loop, "close_loop_envs": min(args.close_loop_envs, 2)})
    else:
        if min(args.iterations, args.num_envs, args.eval_envs) < 1 or not args.seeds or args.eval_seconds <= 0:
            ap.error("--iterations, --num_envs, --eval_envs must be >= 1, --seeds non-empty, --eval_seconds > 0")
        if len(set(args.seeds)) != len(args.seeds):
            ap.error(f"--seeds must be distinct, got {args.seeds}")
        b = Budget(args.iterations, args.num_envs, tuple(args.seeds), args.eval_envs, args.eval_seconds, device,
                   **loop)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:  # --out not writable & co.
        ap.error(f"--out: {exc.filename}: {exc.strerror or exc}" if exc.filename is not None else f"--out: {exc}")
    try:
        results = run_experiments(b, out, progress=progress, jobs=args.jobs, resume=args.resume)
    except UnitFailed as exc:
        print(exc, file=sys.stderr)
        return 1
    except ValueError as exc:  # --resume on results of another budget
        ap.error(str(exc))
    except (ConfigError, CheckpointError) as exc:
        ap.error(str(exc))
    hw = torch.cuda.get_device_name(0) if device.startswith("cuda") else f"{platform.processor() or 'CPU'} ({os.cpu_count()} cores)"
    report = write_report(results, Path(args.report) if args.report else out / "results.md",
                          "python legged_tendon/scripts/experiments.py " + " ".join(argv if argv is not None else sys.argv[1:]),
                          hw, fig_root=out)
    print(report.read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
