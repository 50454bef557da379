"""Multi-process training on the CPU (2 ranks, gloo) through train_task(distributed=True): both ranks step
and update, the averaged gradients keep the parameters identical across ranks, seeds differ by rank, only
rank 0 writes; without torchrun, distributed=True is refused."""

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def ranks(tmp_path_factory):
    out = tmp_path_factory.mktemp("dist")
    worker = Path(__file__).with_name("dist_worker.py")
    env = dict(os.environ, GIT_PYTHON_REFRESH="quiet", MUJOCO_GL="disable", OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node=2", "--master_addr=127.0.0.1",
           f"--master_port={_free_port()}", str(worker), str(out)]
    proc = subprocess.run(cmd, check=False, env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    infos = [json.loads((out / f"rank{r}.json").read_text()) for r in (0, 1)]
    return out, infos


def test_both_ranks_ran_with_gloo(ranks):
    _, infos = ranks
    assert [i["rank"] for i in infos] == [0, 1]
    assert all(i["world"] == 2 and i["backend"] == "gloo" and i["device"] == "cpu" for i in infos)


def test_every_rank_trained_distributed(ranks):
    _, infos = ranks
    assert all(i["distributed"] for i in infos)


def test_parameters_equal_across_ranks_after_update(ranks):
    _, (r0, r1) = ranks
    assert r0["actor"] != r0["actor_before"], "the PPO update did not change the actor"
    assert r0["actor"] == r1["actor"]
    assert r0["critic"] == r1["critic"]


def test_seeds_offset_by_rank(ranks):
    _, (r0, r1) = ranks
    assert r1["seed"] == r0["seed"] + 1


def test_only_rank0_writes(ranks):
    out, (r0, r1) = ranks
    assert r1["run_dir"] is None and r0["run_dir"] is not None
    runs = list((out / "logs" / "dist_test").iterdir())
    assert [str(p) for p in runs] == [r0["run_dir"]]
    assert sorted(p.name for p in Path(r0["run_dir"]).glob("model_*.pt")) == ["model_0.pt"]


def test_distributed_without_torchrun_is_refused(monkeypatch, tmp_path):
    from legged_tendon.rl.train import train_task

    monkeypatch.delenv("WORLD_SIZE", raising=False)
    with pytest.raises(SystemExit, match="torchrun"):
        train_task("biped_jump", device="cpu", num_envs=2, iterations=1, log_root=tmp_path, distributed=True)
    assert list(tmp_path.iterdir()) == []
