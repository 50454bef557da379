"""Failure handling of training runs: checkpoints that do not load, temporaries left by a killed write, and
a CPU training SIGKILLed again and again (at random moments, during start-up, between checkpoints and inside a
checkpoint write) and resumed each time.

The kill chain (one module fixture, ~1-2 min on 2 cores): train.py in a subprocess with 4 envs, 4 steps per
env and iteration, one PPO epoch and a checkpoint every iteration; the test-only hook
``LEGGED_TENDON_TEST_SAVE_DELAY_S`` makes every checkpoint write wait between its temporary file and the rename,
so a kill can land inside it. After every kill ``train.py --resume`` must continue from the newest intact
checkpoint (``args.json``: resume_from / resume_iteration), write model_<it+1>.pt, model_<it+2>.pt, ... whose
saved iteration counter matches the name, and leave no ``*.tmp`` behind. The fast tests before it need no
training."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from legged_tendon import REPO_ROOT
from legged_tendon.rl import runs
from legged_tendon.rl.runs import CheckpointError, clean_stray_tmp, find_checkpoint, load_checkpoint
from legged_tendon.scripts import train as train_script

SCRIPT = REPO_ROOT / "legged_tendon" / "scripts" / "train.py"
EXPERIMENT = "biped_jump"
TINY = ["--task", "biped_jump", "--device", "cpu", "--num_envs", "4", "--seed", "3",
        "--set", "train.runner.num_steps_per_env=4", "--set", "train.runner.save_interval=1",
        "--set", "train.algorithm.num_learning_epochs=1", "--set", "train.algorithm.num_mini_batches=1"]
SAVE_DELAY_S = 0.4  # each checkpoint write waits this long between its .tmp and the rename
START_TIMEOUT_S = 240.0  # imports + env build + first iteration on a busy 2-core machine


def fake_checkpoint(path: Path, it: int) -> Path:
    torch.save({"iter": it, "infos": None, "actor_state_dict": {"w": torch.full((3,), float(it))}}, path)
    return path


def cut(path: Path, keep: float = 0.5) -> Path:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])
    return path


# ------------------------------------------------------------------------------------- no training
def test_truncated_checkpoint_named_and_skipped(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    for it in (0, 5, 10):
        fake_checkpoint(run / f"model_{it}.pt", it)
    cut(run / "model_10.pt")
    (run / "model_5.pt").write_bytes(b"")
    with pytest.raises(CheckpointError, match=r"model_10\.pt: cannot load checkpoint \(truncated or corrupt\?\)"):
        load_checkpoint(run / "model_10.pt")
    warnings: list[str] = []
    assert find_checkpoint(run, report=warnings.append) == run / "model_0.pt"  # the newest intact one
    assert len(warnings) == 3 and "model_10.pt" in warnings[0] and "model_5.pt: empty checkpoint" in warnings[1]
    assert "using" in warnings[2] and "model_0.pt" in warnings[2]
    with pytest.raises(CheckpointError, match=r"model_10\.pt: cannot load"):  # asked for by number: no fallback
        find_checkpoint(run, 10)
    cut(run / "model_0.pt", 0.9)
    with pytest.raises(CheckpointError, match=r"no intact checkpoint \(none of model_10\.pt, model_5\.pt, model_0\.pt loads\)"):
        find_checkpoint(run, report=lambda m: None)
    assert sorted(p.name for p in run.iterdir()) == ["model_0.pt", "model_10.pt", "model_5.pt"]  # nothing deleted


def test_stray_temporaries_of_dead_writers_are_removed(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()  # a pid that no longer runs (reaped)
    host = runs._HOST
    assert runs.tmp_path(run / "model_7.pt").name == f"model_7.pt.{host}-{os.getpid()}.tmp"
    stray = run / f"model_7.pt.{host}-{dead.pid}.tmp"
    stray.write_bytes(b"")
    live = run / f"model_8.pt.{host}-{os.getpid()}.tmp"  # a writer that still runs (this process)
    live.write_bytes(b"x")
    legacy = run / "model_6.pt.tmp"  # older code's name, no writer recorded
    legacy.write_bytes(b"")
    other_host = run / "args.json.otherhost-1.tmp"
    other_host.write_text("{}")
    warnings: list[str] = []
    removed = clean_stray_tmp(run, report=warnings.append)
    assert sorted(p.name for p in removed) == sorted([stray.name, legacy.name])
    assert all("left by an interrupted write" in w for w in warnings) and len(warnings) == 2
    assert str(stray) in " ".join(warnings) and str(legacy) in " ".join(warnings)
    assert live.exists() and other_host.exists()  # a live writer's, and a fresh one from another host
    old = time.time() - 2 * runs.STALE_TMP_S
    os.utime(other_host, (old, old))
    assert clean_stray_tmp(run, report=warnings.append) == [other_host]
    assert live.exists()


def test_atomic_save_leaves_nothing_when_the_write_fails(tmp_path, monkeypatch):
    from legged_tendon.rl.runner import Runner

    class Alg:
        def save(self):
            return {"w": torch.zeros(3)}

    class Logger:
        def save_model(self, path, it):
            pass

    r = Runner.__new__(Runner)
    r.alg, r.logger, r.current_learning_iteration = Alg(), Logger(), 4
    r.save(str(tmp_path / "model_4.pt"))
    assert load_checkpoint(tmp_path / "model_4.pt")["iter"] == 4
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model_4.pt"]

    def half_then_fail(obj, f):
        Path(f).write_bytes(b"PK\x03\x04 half")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(torch, "save", half_then_fail)
    with pytest.raises(OSError, match="No space left"):
        r.save(str(tmp_path / "model_5.pt"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model_4.pt"]  # no model_5.pt, no temporary


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    errors = [ln for ln in lines if "error:" in ln]
    assert len(errors) == 1, err
    return errors[0]


def test_resume_without_an_intact_checkpoint_is_one_line_and_no_run_folder(tmp_path, capsys):
    run = tmp_path / EXPERIMENT / "2026-01-01_00-00-00_old"
    run.mkdir(parents=True)
    cut(fake_checkpoint(run / "model_3.pt", 3))
    before = sorted(p.name for p in (tmp_path / EXPERIMENT).iterdir())
    with pytest.raises(SystemExit) as exc:
        train_script.main(["--device", "cpu", "--num_envs", "2", "--resume", "--log_root", str(tmp_path)])
    assert exc.value.code == 2
    line = _one_error_line(capsys)
    assert line.startswith("train.py: error: --resume:") and "no intact checkpoint" in line and "model_3.pt" in line
    assert sorted(p.name for p in (tmp_path / EXPERIMENT).iterdir()) == before  # no new run folder


def test_train_task_refuses_a_truncated_resume_checkpoint_before_any_run_folder(tmp_path):
    from legged_tendon.rl.train import train_task

    bad = cut(fake_checkpoint(tmp_path / "model_9.pt", 9))
    with pytest.raises(CheckpointError, match=str(bad).replace(".", r"\.")):
        train_task("biped_jump", device="cpu", num_envs=2, iterations=1, log_root=tmp_path / "logs",
                   resume_from=bad, progress=lambda m: None)
    assert not (tmp_path / "logs").exists()


# ------------------------------------------------------------------------------------- kill chain
def _models(run: Path) -> list[int]:
    return sorted(it for it, _ in runs.checkpoints(run))


def _all_models(root: Path) -> list[tuple[int, Path]]:
    base = root / EXPERIMENT
    return sorted(m for d in base.iterdir() if d.is_dir() for m in runs.checkpoints(d)) if base.is_dir() else []


class Proc:
    """One train.py subprocess (its own session, so a SIGKILL reaches all of it), its new run folder."""

    def __init__(self, root: Path, argv: list[str], log: Path):
        self.root, self.log = root, log
        self.before = set((root / EXPERIMENT).iterdir()) if (root / EXPERIMENT).is_dir() else set()
        env = {**os.environ, "LEGGED_TENDON_TEST_SAVE_DELAY_S": str(SAVE_DELAY_S), "PYTHONUNBUFFERED": "1"}
        self.out = open(log, "w")  # noqa: SIM115 - closed in wait()
        self.p = subprocess.Popen([sys.executable, str(SCRIPT), *TINY, "--log_root", str(root), *argv],
                                  stdout=self.out, stderr=subprocess.STDOUT, env=env, start_new_session=True,
                                  cwd=REPO_ROOT)
        self.t0 = time.monotonic()

    def run_dir(self) -> Path | None:
        new = set((self.root / EXPERIMENT).iterdir()) - self.before if (self.root / EXPERIMENT).is_dir() else set()
        return next(iter(new)) if new else None

    def wait_for(self, cond, what: str):
        while True:
            got = cond()
            if got:
                return got
            if self.p.poll() is not None:
                pytest.fail(f"train.py ended (rc {self.p.returncode}) before {what}:\n{self.text()[-3000:]}")
            if time.monotonic() - self.t0 > START_TIMEOUT_S:
                self.kill()
                pytest.fail(f"no {what} after {START_TIMEOUT_S} s:\n{self.text()[-3000:]}")
            time.sleep(0.02)

    def kill(self) -> None:
        if self.p.poll() is None:
            os.killpg(self.p.pid, signal.SIGKILL)
        self.wait()

    def wait(self, timeout: float | None = None) -> int:
        rc = self.p.wait(timeout=timeout)
        self.out.close()
        return rc

    def text(self) -> str:
        self.out.flush()
        return self.log.read_text(errors="replace")


def _check_run(run: Path, expect_from: tuple[int, Path] | None) -> list[int]:
    """The invariants of one run folder: args.json names the checkpoint it continued from, its checkpoints are
    the iterations right after it (no gap), each loads and carries its own iteration."""
    args = json.loads((run / "args.json").read_text())
    start = 0
    if expect_from is None:
        assert args["resume_from"] is None
    else:
        assert args["resume_from"] == str(expect_from[1]) and args["resume_iteration"] == expect_from[0], args
        start = expect_from[0] + 1
    its = _models(run)
    assert its == list(range(start, start + len(its))), (run.name, its)
    for it in its:
        assert load_checkpoint(run / f"model_{it}.pt")["iter"] == it
    return its


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    """Kill a training 4 times (inside a checkpoint write, during start-up, twice at random moments after a
    checkpoint), resume after each, then a final resume that runs to its end. Returns (root, rounds, logs),
    rounds: one dict per process (kind, run folder, the checkpoint it had to continue from, its models)."""
    root = tmp_path_factory.mktemp("fault")
    logs = tmp_path_factory.mktemp("fault_logs")
    rng = random.Random(20261215)
    rounds = []
    plan = ["in_write", "startup", "random", "random"]
    t_all = time.monotonic()
    for k, kind in enumerate(plan + ["final"]):
        expect = max(_all_models(root), default=None)  # what a resume must continue from
        argv = ([] if k == 0 else ["--resume"]) + ["--max_iterations", "2" if kind == "final" else "60",
                                                   "--run_name", f"r{k}"]
        pr = Proc(root, argv, logs / f"round{k}.txt")
        info = {"kind": kind, "expect": expect, "log": pr.log}
        if kind == "in_write":  # after a first whole checkpoint, kill while the next one is a temporary
            run = pr.wait_for(lambda pr=pr: (d := pr.run_dir()) and _models(d) and d, "a first checkpoint")
            tmp = pr.wait_for(lambda run=run: next(iter(run.glob("model_*.tmp")), None), "a checkpoint write")
            pr.kill()
            assert tmp.exists(), "the kill did not land inside the write"
            info["tmp"] = tmp
        elif kind == "startup":
            time.sleep(rng.uniform(0.5, 4.0))
            pr.kill()
        elif kind == "random":
            pr.wait_for(lambda pr=pr: (d := pr.run_dir()) and _models(d), "a first checkpoint")
            time.sleep(rng.uniform(0.0, 2.5))
            pr.kill()
        else:
            assert pr.wait(timeout=START_TIMEOUT_S) == 0, pr.text()[-3000:]
        info["run"] = pr.run_dir()
        rounds.append(info)
    print(f"\nkill chain: {time.monotonic() - t_all:.1f} s")
    for r in rounds:
        print(f"  {r['kind']:>8}: continued from {r['expect'] and r['expect'][0]}, wrote "
              f"{_models(r['run']) if r['run'] else 'no run folder'}" + (f", killed in {r['tmp'].name}" if "tmp" in r else ""))
    return root, rounds


@pytest.mark.slow
def test_every_resume_continues_from_the_newest_intact_checkpoint(chain):
    root, rounds = chain
    assert rounds[0]["expect"] is None
    for r in rounds:
        if r["run"] is None or not (r["run"] / "args.json").exists():
            assert r["kind"] == "startup"  # killed before its run folder was set up
            continue
        its = _check_run(r["run"], r["expect"])
        if r["kind"] != "startup":
            assert its, r
    final = rounds[-1]
    assert _models(final["run"]) == [final["expect"][0] + 1, final["expect"][0] + 2]  # --max_iterations: 2 more
    args = json.loads((final["run"] / "args.json").read_text())
    assert args["iterations"] == 2
    # the chain as a whole: iterations only go forward, by one per PPO iteration
    assert max(_all_models(root))[0] == final["expect"][0] + 2


@pytest.mark.slow
def test_kill_inside_a_write_leaves_the_previous_checkpoint_and_a_temporary_that_is_cleaned(chain):
    _, rounds = chain
    first, second = rounds[0], rounds[1]
    assert second["kind"] == "startup" and second["expect"] == rounds[2]["expect"]  # a kill in start-up changes nothing
    tmp = first["tmp"]
    it_in_write = int(tmp.name.split(".")[0].split("_")[1])
    assert _models(first["run"])[-1] == it_in_write - 1  # that iteration's checkpoint never appeared
    assert second["expect"][0] == it_in_write - 1  # so the next start had to continue from the one before
    assert not tmp.exists()
    # ... and the next start that got as far as looking at the runs removed it, saying so (once)
    later = "".join(r["log"].read_text(errors="replace") for r in rounds[1:])
    assert later.count(f"warning: removed {tmp}") == 1


@pytest.mark.slow
def test_no_stray_files_after_the_chain(chain):
    root, _ = chain
    assert not list(root.rglob("*.tmp"))


@pytest.mark.slow
def test_resume_falls_back_past_a_truncated_newest_checkpoint(chain, tmp_path, capsys):
    """--resume of a run whose newest checkpoint was cut short: a warning names it, and training continues
    from the one before (into a new run folder; the cut file is left as it is)."""
    import shutil

    root, rounds = chain
    final = tmp_path / "copy_of_the_final_run"
    shutil.copytree(rounds[-1]["run"], final)
    newest = max(runs.checkpoints(final))
    cut(newest[1])
    assert train_script.main([*TINY, "--log_root", str(root), "--resume", "--load_run", str(final),
                              "--max_iterations", "1", "--run_name", "fallback"]) == 0
    err = capsys.readouterr().err
    assert f"skipping {newest[1]}: cannot load checkpoint" in err
    new = [d for d in (root / EXPERIMENT).iterdir() if d.name.endswith("_fallback")]
    assert len(new) == 1
    args = json.loads((new[0] / "args.json").read_text())
    assert args["resume_from"] == str(final / f"model_{newest[0] - 1}.pt")
    assert _models(new[0]) == [newest[0]]  # iteration newest-1 + 1 again, from the intact weights


@pytest.mark.slow
def test_a_checkpoint_that_does_not_fit_the_networks_leaves_no_run_folder(chain, capsys):
    """An intact checkpoint of other network sizes: one error line naming the file, exit 2, and the run folder
    that was made for the resumed run is removed again."""
    root, rounds = chain
    ckpt = max(_all_models(root))[1]
    before = sorted((root / EXPERIMENT).iterdir())
    with pytest.raises(SystemExit) as exc:
        train_script.main([*TINY, "--log_root", str(root), "--resume", "--load_run", str(ckpt.parent),
                           "--max_iterations", "1", "--set", "train.actor.hidden_dims=[32, 32]"])
    assert exc.value.code == 2
    line = _one_error_line(capsys)
    assert line.startswith("train.py: error: ") and f"{ckpt}: does not fit this task's networks/config" in line
    assert sorted((root / EXPERIMENT).iterdir()) == before


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:`torch.jit.*:DeprecationWarning", "ignore:.*LeafSpec.*:FutureWarning")
def test_play_falls_back_past_a_truncated_newest_checkpoint(chain, tmp_path, capsys):
    """play.py on a run whose newest checkpoint was cut short and which holds a dead writer's temporary: both
    are named in warnings, the temporary is removed, and the policy played is the newest intact one."""
    import shutil

    from legged_tendon.scripts import play as play_script

    root, rounds = chain
    run = tmp_path / "played_run"
    shutil.copytree(rounds[-1]["run"], run)
    newest = max(runs.checkpoints(run))
    cut(newest[1])
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stray = run / f"model_{newest[0] + 1}.pt.{runs._HOST}-{dead.pid}.tmp"
    stray.write_bytes(b"")
    export = tmp_path / "export"
    assert play_script.main(["--device", "cpu", "--num_envs", "2", "--seconds", "0.1", "--no_usd", "--log_envs",
                             "0", "--load_run", str(run), "--export_dir", str(export)]) == 0
    err = capsys.readouterr().err
    assert f"warning: removed {stray}" in err and not stray.exists()
    assert f"skipping {newest[1]}: cannot load checkpoint" in err
    played = json.loads((export / "metrics.json").read_text())["checkpoint"]
    assert played == str(run / f"model_{newest[0] - 1}.pt")
