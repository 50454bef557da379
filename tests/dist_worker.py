"""Worker for tests/test_distributed.py, started by torchrun with 2 CPU processes (gloo).

Builds the real training stack through legged_tendon.rl.train.build with --distributed, runs one
PPO iteration, then writes what the test checks into <out>/rank<r>.json: the rank, the device, the
seed, a digest of the actor/critic parameters and whether this rank got a run folder.
"""

import argparse
import hashlib
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("GIT_PYTHON_REFRESH", "quiet")
os.environ.setdefault("MUJOCO_GL", "disable")


def digest(module) -> str:
    h = hashlib.sha256()
    for name, p in sorted(module.named_parameters()):
        h.update(name.encode())
        h.update(p.detach().cpu().numpy().tobytes())
    return h.hexdigest()


def main() -> int:
    out = Path(sys.argv[1])
    from legged_tendon.rl.train import build

    args = argparse.Namespace(task="biped_jump", num_envs=2, seed=None, max_iterations=1, device="cpu",
                              headless=True, resume=False, load_run=None, checkpoint=None,
                              experiment_name="dist_test", run_name="", distributed=True, log_root=None)
    runner, env, run_dir, _ = build(args, log_root=out / "logs")
    before = digest(runner.alg.actor)
    runner.learn(1)
    import torch.distributed as dist

    rank = dist.get_rank()
    info = {"rank": rank, "world": dist.get_world_size(), "device": args.device, "seed": runner.cfg["seed"],
            "actor": digest(runner.alg.actor), "critic": digest(runner.alg.critic), "actor_before": before,
            "run_dir": str(run_dir) if run_dir else None, "backend": dist.get_backend()}
    (out / f"rank{rank}.json").write_text(json.dumps(info))
    dist.barrier()
    dist.destroy_process_group()
    return 0


if __name__ == "__main__":
    sys.exit(main())
