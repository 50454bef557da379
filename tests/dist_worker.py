"""Worker for tests/test_distributed.py, started by torchrun with 2 CPU processes (gloo).

Runs the real training stack through legged_tendon.rl.train.train_task with ``distributed=True`` for one
PPO iteration (its Runner wrapped to look inside), then writes what the test checks into
<out>/rank<r>.json: the rank, the device, the seed, a digest of the actor/critic parameters before and
after the update and whether this rank got a run folder.
"""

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
    import legged_tendon.rl.train as train_mod

    seen = {}

    class Inspecting(train_mod.Runner):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            seen["actor_before"] = digest(self.alg.actor)
            seen["env_device"] = str(self.env.device)

        def learn(self, *a, **k):
            super().learn(*a, **k)
            import torch.distributed as dist  # train_task destroys the process group after learn

            seen.update(rank=dist.get_rank(), world=dist.get_world_size(), backend=dist.get_backend(),
                        seed=self.cfg["seed"], actor=digest(self.alg.actor), critic=digest(self.alg.critic),
                        distributed=bool(self.is_distributed))

    train_mod.Runner = Inspecting
    run_dir = train_mod.train_task("biped_jump", device="cpu", num_envs=2, iterations=1, log_root=out / "logs",
                                   experiment_name="dist_test", distributed=True, progress=lambda s: None)
    info = {**seen, "device": seen["env_device"], "run_dir": str(run_dir) if run_dir else None}
    (out / f"rank{seen['rank']}.json").write_text(json.dumps(info))
    return 0


if __name__ == "__main__":
    sys.exit(main())
