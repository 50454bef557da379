"""CSV layout: a header row of column names (see :mod:`columns`), one row per sample, values written
with Python's shortest round-trip float repr (so a round trip is exact), ``\\n`` line ends (after every
row, the last one included), UTF-8. Reading: a last row without its line end may be a file cut inside its
last value (``37.31`` cut to ``3`` still parses), so it is left out with a :class:`LogWarning` naming the
line (the file itself is never changed); a file whose only data row has no line end is refused.
The reader also takes what other loggers and spreadsheets write: a UTF-8 byte-order mark, comment lines
starting with ``#`` before the header (skipped), names and values in double quotes (``"time","0.5"``), and
a comma after every row's last value (an empty last column, dropped when every row has it and the header
ends in an empty name or has one name fewer; a last row cut short is still an error).
The metadata lives in the JSON sidecar ``<file>.meta.json`` next to the CSV.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from legged_tendon.measurements._files import build_log, sidecar_path
from legged_tendon.measurements.columns import flatten, unflatten
from legged_tendon.measurements.log import Log
from legged_tendon.measurements.schema import LogError, dumps_meta, loads_meta
from legged_tendon.measurements.validate import require_joint_names


class LogWarning(UserWarning):
    """A log was read, but part of it was left out (the message names the file, the line and why)."""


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
        hint = ("; a CSV in the logger's own column names is read with a column map instead (workbench "
                "--column-map FILE, docs/log_schema.md)" if path.suffix.lower() == ".csv" else "")
        raise LogError(f"{path}: metadata sidecar {side.name} not found (required next to the file{hint})")
    try:
        text = side.read_bytes()
    except OSError as exc:
        raise LogError(f"{side}: cannot read metadata sidecar: {exc}") from None
    if not text.strip():
        raise LogError(f"{side}: empty metadata sidecar (truncated?)")
    return loads_meta(text, str(side))


def _warn_cut(path: Path, lineno: int, last_value: str, rows_read: int) -> None:
    """A last row without its line end is left out with a LogWarning (LogError if it is the only data row)."""
    what = (f"{path}: truncated file? last row (line {lineno}) has no line end, so its last value "
            f"{last_value.strip()!r} may be cut short")
    if not rows_read:
        raise LogError(f"{what} (every row must end with a newline; add one if the file is complete)")
    warnings.warn(f"{what}: left out ({rows_read} rows read; add a newline if the file is complete)", LogWarning,
                  stacklevel=5)  # the caller of read_log


def _unquote(cell: str) -> str:
    """``cell`` without surrounding blanks and one pair of surrounding double quotes (``"0.5"`` -> ``0.5``)."""
    c = cell.strip()
    if len(c) >= 2 and c[0] == '"' and c[-1] == '"':
        c = c[1:-1].strip()
    return c


def _ends_empty(line: str) -> bool:
    """Whether the row's last field is empty (the row ends in a separator)."""
    return line.rstrip(" \t").endswith(",")


def _trailing_column(header: list[str], body: list[str]) -> bool:
    """Whether the rows carry an empty last column to drop: a comma after every row's last value (the
    logger's habit, not a cut file) while the header ends in an empty name or has one name fewer. Only the
    first data row is looked at unless it fits (so a regular file costs nothing)."""
    if not body or not _ends_empty(body[0]):
        return False
    if header[-1] != "" and body[0].count(",") != len(header):  # neither 'a,b,' nor one more field than 'a,b'
        return False
    return all(_ends_empty(line) for line in body)


def _drop_trailing(line: str) -> str:
    """The row without its last (empty) field."""
    return line[: line.rstrip(" \t").rfind(",")]


def _parse_fast(body: list[str], ncol: int, trailing: bool = False) -> np.ndarray | None:
    """The rows parsed by ``pyarrow.csv`` (several times faster than splitting in Python), or None if it refuses
    them (then ``_parse_rows`` finds and names the problem). An empty cell (or ``""``) is NaN (a missing
    reading); quoted numbers are numbers; ``trailing``: every row has one more, empty, field (not read). Blank
    lines and a last row ending in an empty cell (a cut file?) are left to ``_parse_rows``."""
    if not body or not all(line.strip() for line in body):
        return None
    last = _drop_trailing(body[-1]) if trailing else body[-1]
    if not _unquote(last.rsplit(",", 1)[-1]):
        return None
    try:
        import pyarrow as pa
        import pyarrow.csv as pacsv
    except ImportError:  # pragma: no cover - pyarrow is a dependency
        return None
    names = [f"c{j}" for j in range(ncol + int(trailing))]
    try:
        table = pacsv.read_csv(
            pa.py_buffer("\n".join(body).encode("utf-8") + b"\n"),
            read_options=pacsv.ReadOptions(column_names=names),
            parse_options=pacsv.ParseOptions(ignore_empty_lines=False, newlines_in_values=False),
            convert_options=pacsv.ConvertOptions(column_types={n: pa.float64() for n in names[:ncol]},
                                                 include_columns=names[:ncol], null_values=[""],
                                                 strings_can_be_null=False, quoted_strings_can_be_null=True))
    except (pa.ArrowInvalid, pa.ArrowTypeError):
        return None
    if table.num_rows != len(body):
        return None
    cols = [table.column(j).to_numpy(zero_copy_only=False).astype(np.float64) for j in range(ncol)]
    return np.column_stack(cols) if ncol else np.zeros((len(body), 0))


def _parse_rows(lines: list[str], ncol: int, path: Path, ends_with_newline: bool = True, first: int = 2) -> np.ndarray:
    """Rows of numbers; LogError naming the line for short/long rows or non-numbers, and for a last row
    without its line end (a file cut inside its last value: ``37.31`` cut to ``3`` would parse). An empty
    cell (or ``""``) elsewhere is NaN (a missing reading: ``measurements.dropouts``); values may be quoted.
    ``first``: the file's line number of ``lines[0]`` (the header's plus one)."""
    rows = []
    last = len(lines)
    for k, line in enumerate(lines):
        cells = line.split(",")
        if '"' in line:
            cells = [_unquote(c) for c in cells]
        lineno = k + first
        if len(cells) != ncol:
            if not line.strip():
                raise LogError(f"{path}: line {lineno} is empty (blank lines are not allowed inside the data)")
            if k == last - 1 and len(cells) < ncol:
                raise LogError(f"{path}: truncated file: last row (line {lineno}) has {len(cells)} of {ncol} values")
            raise LogError(f"{path}: line {lineno} has {len(cells)} values, the header has {ncol}")
        if k == last - 1 and not cells[-1].strip():
            raise LogError(f"{path}: truncated file: last row (line {lineno}) ends in an empty value")
        if k == last - 1 and not ends_with_newline:
            _warn_cut(path, lineno, cells[-1], len(rows))
            break
        rows.append([c if c.strip() else "nan" for c in cells])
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
                    raise LogError(f"{path}: line {k + first} column {j + 1}: {cell.strip()!r} "
                                   "is not a number") from None
        raise


def read_csv_table(path: Path) -> tuple[list[str], np.ndarray]:
    """(header names, (rows, columns) float64 data) of a comma-separated numeric table: a BOM, leading ``#``
    comment lines, quoted fields and a trailing comma on every row are accepted, an empty cell is NaN;
    LogError (one line, with the line number) for another separator, short rows, non-numbers or a cut
    last row."""
    try:
        text = path.read_bytes().decode("utf-8-sig")  # a byte-order mark (spreadsheets, Windows tools) is not data
    except UnicodeDecodeError as exc:
        raise LogError(f"{path}: not a UTF-8 text file ({exc})") from None
    text = text.replace("\r\n", "\n")
    ends_with_newline = text.rstrip(" \t").endswith("\n")
    lines = text.split("\n")
    while lines and not lines[-1].strip():
        lines.pop()  # the trailing newline(s)
    h = 0  # index of the header line: after the leading '#' comment lines
    while h < len(lines) and lines[h].lstrip().startswith("#"):
        h += 1
    if h == len(lines):
        raise LogError(f"{path}: no header row (empty file{' but for comment lines' if h else ''}; truncated?)")
    head = lines[h]
    if "," not in head:
        for sep, name in ((";", "semicolons"), ("\t", "tabs"), (" ", "spaces")):
            if sep in head.strip():
                raise LogError(f"{path}: the header's columns are separated by {name}; this reader expects commas "
                               "(e.g. a spreadsheet's 'CSV (comma delimited)' export)")
    header = [_unquote(c) for c in head.split(",")]
    body = lines[h + 1:]
    trailing = _trailing_column(header, body)
    ncol = len(header) - int(trailing and header[-1] == "")
    header = header[:ncol]
    # the fast parser for a well-formed file; the exact checks (and their messages) otherwise, and for a file
    # whose last row has no line end (rare: _parse_rows decides about that row)
    data = _parse_fast(body, ncol, trailing) if ends_with_newline and len(body) > 1 else None
    if data is None:
        if trailing:
            body = [_drop_trailing(line) for line in body]
        data = _parse_rows(body, ncol, path, ends_with_newline, first=h + 2)
    return header, data


def read_csv(path: Path) -> Log:
    """Read a CSV log and its sidecar; LogError for missing sidecar, bad header or truncated rows."""
    meta = read_meta_sidecar(path)
    joint_names = require_joint_names(meta, str(sidecar_path(path)))  # names the per-joint columns
    header, data = read_csv_table(path)
    cols = [data[:, j] for j in range(len(header))]
    return build_log(unflatten(header, cols, joint_names, str(path)), meta, path)
