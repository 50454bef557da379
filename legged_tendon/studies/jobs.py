"""The experiments' units as concurrent worker processes.

``run_parallel(budget, out, jobs)`` runs the (task, seed) units of ``studies.experiments`` as at most ``jobs``
worker processes (``python -m legged_tendon.scripts.experiments --only TASK SEED ...``); each worker runs
``run_worker``, which leaves its unit's result (a pickled ``UnitResult``) in ``out``/parts/, and the parent
reads the parts back in the units' order for ``studies.experiments.merge_units``.

"""

from __future__ import annotations

import os
import pickle
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from legged_tendon.studies.budget import Budget, UnitResult, units
from legged_tendon.studies.units import run_unit
from legged_tendon.utils.eta import Eta


def part_path(out: Path, task: str, seed: int, suffix: str = ".pkl") -> Path:
    """<out>/parts/<task>_s<seed><suffix>: where a worker leaves its unit's result (and its output log)."""
    return out / "parts" / f"{task}_s{seed}{suffix}"


def budget_path(out: Path) -> Path:
    """<out>/parts/budget.json: the budget the parts in <out>/parts/ were made with."""
    return out / "parts" / "budget.json"


def write_budget(out: Path, b: Budget) -> Path:
    """Record the budget of the parts that will be written to <out>/parts/ (temp file + rename)."""
    path = budget_path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(b.to_json())
    os.replace(tmp, path)
    return path


def finished_units(b: Budget, out: Path) -> list[tuple[str, int]]:
    """The (task, seed) units of ``b`` whose results are already in <out>/parts/ (what ``--resume`` skips).

    ValueError if those parts were made with another budget (naming the settings that differ): results of
    different budgets are never merged."""
    path = budget_path(out)
    if not path.is_file():
        return []
    import json

    old, new = json.loads(path.read_text()), json.loads(b.to_json())
    differ = sorted(k for k in set(old) | set(new) if k != "seeds" and old.get(k) != new.get(k))
    if differ:
        raise ValueError(f"--resume: the results in {path.parent} were made with another budget "
                         f"({', '.join(f'{k}: {old.get(k)!r} there, {new.get(k)!r} now' for k in differ)})")
    return [(t, s) for t, s in units(b) if s in old.get("seeds", []) and part_path(out, t, s).is_file()]


def write_part(path: Path, unit: UnitResult) -> Path:
    """Pickle a unit's result through a temp file + rename (the parent never reads half a file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        pickle.dump(unit, f)
    os.replace(tmp, path)
    return path


def read_part(path: Path) -> UnitResult:
    """A unit's result written by ``write_part``."""
    with open(path, "rb") as f:
        return pickle.load(f)


def run_worker(b: Budget, out: Path, task: str, seed: int, progress: Callable[[str], None] = print) -> Path:
    """Worker mode: run one unit and leave its result in <out>/parts/; returns the part's path."""
    return write_part(part_path(out, task, seed), run_unit(task, seed, b, out, progress))


def worker_argv(b: Budget, out: Path, task: str, seed: int) -> list[str]:
    """Command-line arguments of ``legged_tendon.scripts.experiments`` that run one unit as a worker."""
    return ["--only", task, str(seed), "--budget_json", b.to_json(), "--out", str(out)]  # workers share our cwd


_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def _echoed(line: str, in_traceback: bool) -> str | None:
    """A worker's output line as echoed by the parent (colour codes and padding removed), or None if not echoed:
    lines starting with "[", rsl_rl's "Learning iteration" lines, and everything from a traceback on."""
    s = _ANSI.sub("", line).rstrip()
    if in_traceback:
        return s
    s = s.strip()
    return s if s.startswith(("[", "Traceback")) or "Learning iteration" in s else None


class UnitFailed(RuntimeError):
    """A worker exited non-zero, or the run was interrupted by a signal."""


def run_parallel(b: Budget, out: Path, jobs: int, progress: Callable[[str], None] = print,
                 only: Sequence[tuple[str, int]] | None = None) -> list[UnitResult]:
    """Run every unit (or the (task, seed) units in ``only``) as one of at most ``jobs`` concurrent workers;
    returns their results in that order.

    Each worker's full output goes to <out>/parts/<task>_s<seed>.log; lines starting with "[", rsl_rl's
    "Learning iteration" lines and tracebacks are echoed with a "[task/seed]" prefix. If a worker fails, no
    further unit starts, the running ones finish (their checkpoints and parts stay on disk), then
    ``UnitFailed`` names the first failed unit. SIGTERM/SIGINT are forwarded to the running workers (their
    training stops after the current iteration with a checkpoint), no further unit starts, and
    ``UnitFailed`` is raised once they have exited."""
    chosen = list(units(b) if only is None else only)
    todo = list(chosen)
    total = len(todo)
    if not todo:
        return []
    progress(f"[experiments] {total} units on up to {jobs} worker processes")
    eta = Eta(total)
    for task, seed in todo:
        part_path(out, task, seed).unlink(missing_ok=True)
    part_path(out, *todo[0]).parent.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    env.setdefault("OMP_NUM_THREADS", str(max(1, (os.cpu_count() or 1) // jobs)))
    lock = threading.Lock()
    running: dict[tuple[str, int], tuple[subprocess.Popen, threading.Thread]] = {}
    failed: list[tuple[str, int, int]] = []  # (task, seed, exit code)
    signalled: list[int] = []

    def pump(key: str, proc: subprocess.Popen, log: Path) -> None:
        tb = False
        with open(log, "w") as f:
            for line in proc.stdout:
                f.write(line)
                tb = tb or line.startswith("Traceback")
                if (shown := _echoed(line, tb)) is not None:
                    with lock:
                        progress(f"[{key}] {shown}")

    def forward(signum, _frame) -> None:
        signalled.append(signum)
        for proc, _ in list(running.values()):
            if proc.poll() is None:
                proc.send_signal(signum)

    main = threading.current_thread() is threading.main_thread()
    old = {s: signal.signal(s, forward) for s in (signal.SIGTERM, signal.SIGINT)} if main else {}
    try:
        while todo or running:
            while todo and len(running) < jobs and not failed and not signalled:
                task, seed = todo.pop(0)
                key = f"{task}/{seed}"
                proc = subprocess.Popen([sys.executable, "-m", "legged_tendon.scripts.experiments",
                                         *worker_argv(b, out, task, seed)], stdout=subprocess.PIPE,
                                        stderr=subprocess.STDOUT, text=True, bufsize=1, env=env)
                th = threading.Thread(target=pump, args=(key, proc, part_path(out, task, seed, ".log")), daemon=True)
                th.start()
                running[(task, seed)] = (proc, th)
            if (failed or signalled) and not running:
                break
            time.sleep(0.1)
            for (task, seed), (proc, th) in list(running.items()):
                if proc.poll() is not None:
                    th.join()
                    del running[(task, seed)]
                    if proc.returncode != 0:
                        failed.append((task, seed, proc.returncode))
                    with lock:
                        progress(f"[experiments] {task}/{seed} {'finished' if proc.returncode == 0 else 'FAILED'}: "
                                 f"{eta.step()}")
    finally:
        for proc, _ in running.values():  # only left here if the loop itself raised: stop the workers too
            proc.terminate()
            proc.wait()
        for s, h in old.items():
            signal.signal(s, h)
    if signalled:
        raise UnitFailed(f"experiments interrupted by {signal.Signals(signalled[0]).name}; checkpoints of the "
                         f"running units are under {out / 'logs'}")
    if failed:
        task, seed, rc = failed[0]
        raise UnitFailed(f"experiments: unit {task}/{seed} failed (exit code {rc}); its output: "
                         f"{part_path(out, task, seed, '.log')}")
    return [read_part(part_path(out, task, seed)) for task, seed in chosen]
