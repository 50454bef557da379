"""File helpers shared by the readers and writers: input checks and atomic, no-clobber writes.

Readers only ever open inputs read-only. Writers write a temporary file next to the target, flush it
to disk and then publish it with one rename (``overwrite=True``) or one hard link that fails if the
target exists (``overwrite=False``), so a reader never sees a half-written log.
"""

from __future__ import annotations

import json
import os
import tomllib
import uuid
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from legged_tendon.measurements.log import Log
from legged_tendon.measurements.schema import SIDECAR_SUFFIX, LogError


def read_map_file(path: str | Path, what: str) -> dict[str, Any]:
    """The table in a TOML (``.toml``) or JSON file (a topic map, a column map); LogError naming the file and
    ``what`` it should be when it is missing, unparsable or not a table."""
    p = Path(path)
    try:
        text = p.read_text()
        doc = tomllib.loads(text) if p.suffix == ".toml" else json.loads(text)
    except FileNotFoundError:
        raise LogError(f"{p}: {what} not found") from None
    except (ValueError, tomllib.TOMLDecodeError) as exc:
        raise LogError(f"{p}: not a valid {'TOML' if p.suffix == '.toml' else 'JSON'} {what} ({exc})") from None
    if not isinstance(doc, dict):
        raise LogError(f"{p}: a {what} is a table")
    return doc


def check_input(path: Path) -> None:
    """LogError unless ``path`` is an existing, non-empty regular file."""
    if not path.exists():
        raise LogError(f"{path}: file not found")
    if not path.is_file():
        raise LogError(f"{path}: not a regular file")
    if path.stat().st_size == 0:
        raise LogError(f"{path}: empty file (0 bytes; truncated?)")


def build_log(channels: dict, meta: dict, path: Path) -> Log:
    """A Log from what a reader found, with the file named in any structural error."""
    try:
        return Log(channels, meta)
    except LogError as exc:
        raise LogError(f"{path}: {exc}") from None


def sidecar_path(path: Path) -> Path:
    """The metadata sidecar of a CSV/MCAP file: ``<file>.meta.json``."""
    return path.with_name(path.name + SIDECAR_SUFFIX)


def _tmp_name(target: Path) -> Path:
    return target.with_name(f".{target.name}.{uuid.uuid4().hex[:12]}.tmp")


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _publish(tmp: Path, target: Path, overwrite: bool) -> None:
    """Move ``tmp`` to ``target`` atomically; without ``overwrite`` never replace an existing file."""
    if overwrite:
        os.replace(tmp, target)
        return
    try:
        os.link(tmp, target)  # atomic and fails if target exists
    except FileExistsError:
        raise LogError(f"{target}: file exists (pass overwrite=True to replace it)") from None
    except OSError:  # file system without hard links: check, then rename (small race window)
        if target.exists():
            raise LogError(f"{target}: file exists (pass overwrite=True to replace it)") from None
        os.replace(tmp, target)
        return
    os.unlink(tmp)


def atomic_write(targets: Sequence[Path], write_fn: Callable[[list[Path]], None], *, overwrite: bool) -> None:
    """Write one or more files atomically: ``write_fn(tmp_paths)`` fills temporaries that are then
    published; ``targets[0]`` is the main file and is published last, after its companions (for CSV:
    the sidecar first, then the data file), so a reader that sees it also finds the sidecar.

    LogError if a target exists and ``overwrite`` is False, or if its folder does not exist.
    """
    for target in targets:
        if not target.parent.is_dir():
            raise LogError(f"{target}: folder {target.parent} does not exist")
        if target.exists() and not overwrite:
            raise LogError(f"{target}: file exists (pass overwrite=True to replace it)")
        if target.is_dir():
            raise LogError(f"{target}: is a folder")
    tmps = [_tmp_name(t) for t in targets]
    published: list[Path] = []
    try:
        write_fn(tmps)
        for tmp in tmps:
            _fsync(tmp)
        for tmp, target in reversed(list(zip(tmps, targets))):
            _publish(tmp, target, overwrite)
            published.append(target)
    except BaseException:
        if not overwrite:  # undo a partial multi-file publish (we created these files)
            for target in published:
                target.unlink(missing_ok=True)
        raise
    finally:
        for tmp in tmps:
            tmp.unlink(missing_ok=True)
