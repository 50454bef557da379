"""CSV layout: a header row of column names (see :mod:`columns`), one row per sample, values written
with Python's shortest round-trip float repr (so a round trip is exact), ``\\n`` line ends (after every
row, the last one included: a last row without one is refused as possibly cut short), UTF-8.
The metadata lives in the JSON sidecar ``<file>.meta.json`` next to the CSV.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from legged_tendon.measurements._files import build_log, sidecar_path
from legged_tendon.measurements.columns import flatten, unflatten
from legged_tendon.measurements.log import Log
from legged_tendon.measurements.schema import LogError, dumps_meta, loads_meta
from legged_tendon.measurements.validate import require_joint_names


def write_csv(log: Log, tmp_csv: Path, tmp_meta: Path, meta: dict, src: str) -> None:
    """Write the data to ``tmp_csv`` and the completed ``meta`` to ``tmp_meta``."""
    names, cols = flatten(log, src)
    table = np.stack(cols, axis=1) if cols else np.zeros((0, 0))
    with open(tmp_csv, "w", encoding="utf-8", newline="\n") as f:
        f.write(",".join(names) + "\n")
        f.writelines(",".join(map(repr, row)) + "\n" for row in table.tolist())
    tmp_meta.write_text(dumps_meta(meta, indent=2) + "\n", encoding="utf-8")


def read_meta_sidecar(path: Path) -> dict:
    """The metadata of a CSV/MCAP file from its ``<file>.meta.json`` sidecar."""
    side = sidecar_path(path)
    if not side.is_file():
        raise LogError(f"{path}: metadata sidecar {side.name} not found (required next to the file)")
    try:
        text = side.read_bytes()
    except OSError as exc:
        raise LogError(f"{side}: cannot read metadata sidecar: {exc}") from None
    if not text.strip():
        raise LogError(f"{side}: empty metadata sidecar (truncated?)")
    return loads_meta(text, str(side))


def _parse_rows(lines: list[str], ncol: int, path: Path, ends_with_newline: bool = True) -> np.ndarray:
    """Rows of numbers; LogError naming the line for short/long rows or non-numbers, and for a last row
    without its line end (a file cut inside its last value: ``37.31`` cut to ``3`` would parse)."""
    rows = []
    last = len(lines)  # line numbers: header is line 1, data starts at line 2
    for k, line in enumerate(lines):
        cells = line.split(",")
        if len(cells) != ncol:
            lineno = k + 2
            if not line.strip():
                raise LogError(f"{path}: line {lineno} is empty (blank lines are not allowed inside the data)")
            if k == last - 1 and len(cells) < ncol:
                raise LogError(f"{path}: truncated file: last row (line {lineno}) has {len(cells)} of {ncol} values")
            raise LogError(f"{path}: line {lineno} has {len(cells)} values, the header has {ncol}")
        if k == last - 1 and not cells[-1].strip():
            raise LogError(f"{path}: truncated file: last row (line {k + 2}) ends in an empty value")
        if k == last - 1 and not ends_with_newline:
            raise LogError(f"{path}: truncated file? last row (line {k + 2}) has no line end, so its last value "
                           f"{cells[-1].strip()!r} may be cut short (every row must end with a newline; add one "
                           "if the file is complete)")
        rows.append(cells)
    if not rows:
        return np.zeros((0, ncol))
    try:
        return np.array(rows, dtype=np.float64)
    except ValueError:
        for k, cells in enumerate(rows):
            for j, cell in enumerate(cells):
                try:
                    float(cell)
                except ValueError:
                    raise LogError(f"{path}: line {k + 2} column {j + 1}: {cell.strip()!r} is not a number") from None
        raise


def read_csv(path: Path) -> Log:
    """Read a CSV log and its sidecar; LogError for missing sidecar, bad header or truncated rows."""
    meta = read_meta_sidecar(path)
    joint_names = require_joint_names(meta, str(sidecar_path(path)))  # names the per-joint columns
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise LogError(f"{path}: not a UTF-8 text file ({exc})") from None
    text = text.replace("\r\n", "\n")
    ends_with_newline = text.rstrip(" \t").endswith("\n")
    lines = text.split("\n")
    while lines and not lines[-1].strip():
        lines.pop()  # the trailing newline(s)
    if not lines:
        raise LogError(f"{path}: no header row (empty file; truncated?)")
    header = [c.strip() for c in lines[0].split(",")]
    data = _parse_rows(lines[1:], len(header), path, ends_with_newline)
    cols = [data[:, j] for j in range(len(header))]
    return build_log(unflatten(header, cols, joint_names, str(path)), meta, path)
