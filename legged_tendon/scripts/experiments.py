"""Reproduce the paper's comparisons in simulation and test transfer to a plant with hidden effects.

    python legged_tendon/scripts/experiments.py --device cuda:0                # full budget (GPU)
    python legged_tendon/scripts/experiments.py --smoke --out /tmp/exp         # tiny CPU budget (CI)

Trains biped_jump, biped_jump_static and biped_jump_direct with the same budget and seeds,
evaluates each on its training model and on the plant, writes <out>/results.json, figures and a
Markdown report (docs/results.md for a full run).
"""

from __future__ import annotations

import os
import platform
import sys

os.environ.setdefault("GIT_PYTHON_REFRESH", "quiet")
os.environ.setdefault("MUJOCO_GL", "disable")


def main(argv: list[str] | None = None) -> int:
    import argparse
    from pathlib import Path

    import torch

    from legged_tendon.rl.experiments import Budget, main_args, run_experiments, write_report

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    main_args(ap)
    args = ap.parse_args(argv)
    device = args.device or ("cuda:0" if torch.cuda.is_available() else "cpu")
    if args.smoke:
        b = Budget(iterations=2, num_envs=4, seeds=(1,), eval_envs=2, eval_seconds=2.0, device=device)
    else:
        if min(args.iterations, args.num_envs, args.eval_envs) < 1 or not args.seeds or args.eval_seconds <= 0:
            ap.error("--iterations, --num_envs, --eval_envs must be >= 1, --seeds non-empty, --eval_seconds > 0")
        b = Budget(args.iterations, args.num_envs, tuple(args.seeds), args.eval_envs, args.eval_seconds, device)
    out = Path(args.out)
    results = run_experiments(b, out, progress=lambda m: print(m, file=sys.stderr, flush=True))
    hw = torch.cuda.get_device_name(0) if device.startswith("cuda") else f"{platform.processor() or 'CPU'} ({os.cpu_count()} cores)"
    report = write_report(results, Path(args.report) if args.report else out / "results.md",
                          "python legged_tendon/scripts/experiments.py " + " ".join(argv if argv is not None else sys.argv[1:]),
                          hw)
    print(report.read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
