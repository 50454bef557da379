"""Where a result came from: command, git commit, machine, package versions, date (for results files,
run folders and reports)."""

from __future__ import annotations

import datetime
import os
import platform
import shlex
import subprocess
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

from legged_tendon import REPO_ROOT

PACKAGES = ("legged_tendon", "warp-lang", "newton", "mujoco-warp", "mujoco", "torch", "rsl-rl-lib", "numpy", "scipy")


def _version(name: str) -> str | None:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def git_state(root: Path | None = None) -> dict[str, Any]:
    """{"commit", "dirty"} of the checkout the package runs from (None for an installed package)."""
    root = root or REPO_ROOT
    if not (root / ".git").exists():
        return {"commit": None, "dirty": None}
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                                timeout=10, check=True).stdout.strip()
        status = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                                capture_output=True, text=True, timeout=10, check=True).stdout
        return {"commit": commit, "dirty": bool(status.strip())}
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}


def hardware(device: str | None = None) -> str:
    """One line: CPU model and core count, and the GPU when ``device`` is CUDA."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    out = f"{cpu}, {os.cpu_count()} CPU cores, {platform.system()} {platform.release()}"
    if device and str(device).startswith("cuda"):
        try:
            import torch

            out += f"; GPU {torch.cuda.get_device_name(torch.device(device))}"
        except Exception:  # noqa: BLE001 - no CUDA here: say so rather than fail a results file
            out += "; GPU (name not available)"
    return out


def provenance(argv: list[str] | None = None, device: str | None = None) -> dict[str, Any]:
    """The record written into results files and run folders."""
    args = sys.argv if argv is None else argv
    return {"command": shlex.join([Path(sys.executable).name, *map(str, args)]),
            "cwd": os.getcwd(),
            "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "hardware": hardware(device),
            "python": platform.python_version(),
            "packages": {p: v for p in PACKAGES if (v := _version(p)) is not None},
            **{f"git_{k}": v for k, v in git_state().items()}}


def format_provenance(p: dict[str, Any]) -> str:
    """Markdown lines of a provenance record."""
    pk = ", ".join(f"{k} {v}" for k, v in p.get("packages", {}).items())
    commit = p.get("git_commit") or "not a git checkout"
    if p.get("git_dirty"):
        commit += " (with uncommitted changes)"
    return "\n".join([f"Command: `{p.get('command', '(not recorded)')}`  ", f"Hardware: {p.get('hardware', '(not recorded)')}  ",
                      f"Code: {commit}; Python {p.get('python', '?')}; {pk}  ", f"Date: {p.get('date', '?')}"])
