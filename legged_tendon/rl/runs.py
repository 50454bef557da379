"""Run folders: logs/<experiment>/<timestamp>_<run_name>/ with model_<it>.pt and the resolved configs."""

from __future__ import annotations

import json
import os
import re
from datetime import datetime
from pathlib import Path
from typing import Any

from legged_tendon import default_log_root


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


def write_json_atomic(path: Path, data: Any) -> None:
    """Write JSON through a temp file + rename (never a half-written file)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=True, default=str))
    os.replace(tmp, path)


_MODEL_RE = re.compile(r"model_(\d+)\.pt$")


def find_run(experiment: str, load_run: str | None = None, root: Path | None = None) -> Path:
    """The run folder to resume/play: ``load_run`` (name or path) or the newest by modification time."""
    base = Path(root or default_log_root()) / experiment
    if load_run:
        p = Path(load_run)
        cand = p if p.is_dir() else base / load_run
        if not cand.is_dir():
            raise FileNotFoundError(f"--load_run: no run folder {load_run!r} under {base}")
        return cand
    runs = [d for d in base.glob("*") if d.is_dir() and any(d.glob("model_*.pt"))] if base.is_dir() else []
    if not runs:
        raise FileNotFoundError(f"no runs with checkpoints under {base} (train first, or pass --load_run)")
    return max(runs, key=lambda d: d.stat().st_mtime)


def find_checkpoint(run_dir: Path, checkpoint: int | None = None) -> Path:
    """model_<checkpoint>.pt in ``run_dir``, or the one with the highest iteration."""
    if checkpoint is not None and checkpoint >= 0:
        p = run_dir / f"model_{checkpoint}.pt"
        if not p.exists():
            raise FileNotFoundError(f"--checkpoint: {p} does not exist")
        return p
    models = [(int(m.group(1)), f) for f in run_dir.glob("model_*.pt") if (m := _MODEL_RE.search(f.name))]
    if not models:
        raise FileNotFoundError(f"no model_<it>.pt in {run_dir}")
    return max(models)[1]
