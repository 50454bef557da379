"""Run folders: logs/<experiment>/<timestamp>_<run_name>/ with model_<it>.pt and the resolved configs.

Files in a run folder are written atomically: a temporary ``<name>.<host>-<pid>.tmp`` next to the
target, flushed to disk, then renamed over it. A process killed mid-write leaves only such a temporary;
``clean_stray_tmp`` removes the ones whose writer is gone (with a warning naming them), and
``find_checkpoint`` skips checkpoints that do not load (a copy cut short, a full disk) with a warning
naming them, falling back to the newest intact one.
"""

from __future__ import annotations

import json
import os
import re
import socket
import sys
import time
from collections.abc import Callable
from datetime import datetime
from pathlib import Path
from typing import Any

from legged_tendon import default_log_root


class CheckpointError(ValueError):
    """A checkpoint that cannot be used (truncated or corrupt file, no intact checkpoint in a run folder);
    the message names the file."""


def warn(msg: str) -> None:
    """One warning line on stderr."""
    print(f"warning: {msg}", file=sys.stderr, flush=True)


def new_run_dir(experiment: str, run_name: str = "", root: Path | None = None) -> Path:
    """Create logs/<experiment>/<YYYY-mm-dd_HH-MM-SS>[_<run_name>] (unique)."""
    root = Path(root or default_log_root()) / experiment
    stamp = datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
    name = f"{stamp}_{run_name}" if run_name else stamp
    path = root / name
    i = 1
    while path.exists():
        path = root / f"{name}-{i}"
        i += 1
    path.mkdir(parents=True)
    return path


# ------------------------------------------------------------------------------- atomic writes
_HOST = re.sub(r"[^A-Za-z0-9_-]", "_", socket.gethostname()) or "host"
_TMP_RE = re.compile(r"^(?P<target>.+?)\.(?P<host>[A-Za-z0-9_-]+)-(?P<pid>\d+)\.tmp$")
STALE_TMP_S = 600.0  # a temporary older than this is stale whoever wrote it (a write takes seconds)


def tmp_path(path: str | Path) -> Path:
    """The temporary file an atomic write of ``path`` goes through: ``<name>.<host>-<pid>.tmp``."""
    path = Path(path)
    return path.with_name(f"{path.name}.{_HOST}-{os.getpid()}.tmp")


def fsync_file(path: str | Path) -> None:
    """Flush ``path``'s data to disk (so the rename that follows never publishes an empty file)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def publish(tmp: Path, path: Path) -> None:
    """Flush ``tmp`` and rename it over ``path``; the test hook ``LEGGED_TENDON_TEST_SAVE_DELAY_S`` (seconds)
    sleeps between the two, so a test can kill the process inside a write."""
    fsync_file(tmp)
    delay = os.environ.get("LEGGED_TENDON_TEST_SAVE_DELAY_S")
    if delay:
        time.sleep(float(delay))
    os.replace(tmp, path)


def write_json_atomic(path: Path, data: Any) -> None:
    """Write JSON through a temp file + rename (never a half-written file)."""
    path = Path(path)
    tmp = tmp_path(path)
    try:
        tmp.write_text(json.dumps(data, indent=2, sort_keys=True, default=str))
        fsync_file(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, someone else's
        return True
    return True


def _is_stale(tmp: Path, now: float) -> bool:
    """A temporary is stale when its writer is gone: on this host, its pid no longer runs; from another host
    (or with no writer in its name, written by older code) when it is older than ``STALE_TMP_S``."""
    try:
        age = now - tmp.stat().st_mtime
    except FileNotFoundError:
        return False
    m = _TMP_RE.match(tmp.name)
    if m and m["host"] == _HOST:
        return not _pid_alive(int(m["pid"])) or age > 6 * STALE_TMP_S
    return age > STALE_TMP_S or (m is None and tmp.name.startswith("model_"))


def clean_stray_tmp(run_dir: Path, report: Callable[[str], None] = warn) -> list[Path]:
    """Remove the stale temporaries of atomic writes (``*.tmp``) in ``run_dir`` and report each; returns them.
    Temporaries of a live writer (another training still saving into this folder) are left alone."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        return []
    now = time.time()
    removed = []
    for tmp in sorted(run_dir.glob("*.tmp")):
        if tmp.is_file() and _is_stale(tmp, now):
            try:
                size = tmp.stat().st_size
                tmp.unlink()
            except FileNotFoundError:
                continue
            removed.append(tmp)
            report(f"removed {tmp} ({size} bytes): left by an interrupted write")
    return removed


def clean_experiment_tmp(experiment: str, root: Path | None = None, report: Callable[[str], None] = warn
                         ) -> list[Path]:
    """``clean_stray_tmp`` on every run folder of logs/<experiment>/ (a training killed mid-write leaves its
    temporary in its own run folder, which a later ``--resume`` may not read)."""
    base = Path(root or default_log_root()) / experiment
    if not base.is_dir():
        return []
    return [p for d in sorted(base.iterdir()) if d.is_dir() for p in clean_stray_tmp(d, report)]


# -------------------------------------------------------------------------------- checkpoints
_MODEL_RE = re.compile(r"^model_(\d+)\.pt$")


def checkpoints(run_dir: Path) -> list[tuple[int, Path]]:
    """(iteration, path) of every ``model_<it>.pt`` in ``run_dir``, highest iteration first."""
    models = [(int(m.group(1)), f) for f in Path(run_dir).glob("model_*.pt") if (m := _MODEL_RE.match(f.name))]
    return sorted(models, reverse=True)


def load_checkpoint(path: Path, map_location: str = "cpu") -> dict:
    """The saved dict of a checkpoint; CheckpointError naming the file if it does not load (truncated,
    corrupt) or is not an rsl_rl checkpoint."""
    import torch

    path = Path(path)
    try:
        if path.stat().st_size == 0:
            raise CheckpointError(f"{path}: empty checkpoint file (0 bytes; truncated?)")
        saved = torch.load(path, weights_only=False, map_location=map_location)
    except CheckpointError:
        raise
    except FileNotFoundError:
        raise CheckpointError(f"{path}: checkpoint not found") from None
    except Exception as exc:  # noqa: BLE001 - torch/zip/pickle errors of a cut or corrupt file
        reason = " ".join(str(exc).split()).split(". ")[0][:160] or type(exc).__name__  # its first sentence
        raise CheckpointError(f"{path}: cannot load checkpoint (truncated or corrupt?): {reason}") from None
    if not isinstance(saved, dict) or isinstance(saved.get("iter"), bool) or not isinstance(saved.get("iter"), int):
        raise CheckpointError(f"{path}: not a training checkpoint (no integer 'iter' entry)")
    return saved


def find_run(experiment: str, load_run: str | None = None, root: Path | None = None) -> Path:
    """The run folder to resume/play: ``load_run`` (name or path) or the newest by modification time."""
    base = Path(root or default_log_root()) / experiment
    if load_run:
        p = Path(load_run)
        cand = p if p.is_dir() else base / load_run
        if not cand.is_dir():
            raise FileNotFoundError(f"--load_run: no run folder {load_run!r} under {base}")
        return cand
    runs = [d for d in base.glob("*") if d.is_dir() and checkpoints(d)] if base.is_dir() else []
    if not runs:
        raise FileNotFoundError(f"no runs with checkpoints under {base} (train first, or pass --load_run)")
    return max(runs, key=lambda d: d.stat().st_mtime)


def find_checkpoint(run_dir: Path, checkpoint: int | None = None, report: Callable[[str], None] = warn) -> Path:
    """model_<checkpoint>.pt in ``run_dir``, or the newest intact one (highest iteration that loads).

    A given ``checkpoint`` must exist and load (FileNotFoundError / CheckpointError otherwise). Without one,
    checkpoints that do not load are skipped, each reported (``report``) by name; CheckpointError if none loads.
    """
    run_dir = Path(run_dir)
    if checkpoint is not None and checkpoint >= 0:
        p = run_dir / f"model_{checkpoint}.pt"
        if not p.exists():
            raise FileNotFoundError(f"--checkpoint: {p} does not exist")
        load_checkpoint(p)
        return p
    models = checkpoints(run_dir)
    if not models:
        raise FileNotFoundError(f"no model_<it>.pt in {run_dir}")
    bad = []
    for _, p in models:
        try:
            load_checkpoint(p)
        except CheckpointError as exc:
            bad.append(p.name)
            report(f"skipping {exc}")
            continue
        if bad:
            report(f"using {p} (the newest intact checkpoint of {run_dir})")
        return p
    raise CheckpointError(f"{run_dir}: no intact checkpoint (none of {', '.join(bad)} loads)")
