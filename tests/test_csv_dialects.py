"""What other loggers write: CSV dialects (byte-order mark, leading '#' comments, a comma after every row,
quoted names and values) read as the plain file does, on the fast and the careful path; a Parquet null read
as NaN like an empty CSV cell; a float32 epoch time axis named as such in the duplicated-time error."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from legged_tendon.measurements import Log, LogError, LogWarning, read_log, validate_log, write_log
from legged_tendon.measurements import io_csv
from legged_tendon.measurements.dropouts import fill_dropouts

RATE = 50.0  # Hz
NAMES = ["a", "b"]


def _log(T: int = 6) -> Log:
    t = np.arange(T) / RATE
    q = np.stack([0.1 * np.arange(T) - 0.25, np.sin(np.arange(T)) / 3.0], axis=1)  # rad, not round numbers
    return Log({"time": t, "q": q, "x_z": np.arange(T, dtype=float)[:, None] ** 0.5},
               {"robot": "x", "rate_hz": RATE, "joint_names": NAMES})


@pytest.fixture
def plain(tmp_path) -> tuple[Path, str]:
    """A CSV written by ``write_log`` (header + rows, each ending in '\\n') and its text."""
    path = write_log(_log(), tmp_path / "plain.csv")
    return path, path.read_text(encoding="utf-8")


def _variant(plain: tuple[Path, str], name: str, text: str | bytes) -> Path:
    """``text`` written as ``<name>.csv`` with a copy of the plain file's sidecar."""
    src, _ = plain
    path = src.with_name(f"{name}.csv")
    path.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8"))
    path.with_name(path.name + ".meta.json").write_bytes(src.with_name(src.name + ".meta.json").read_bytes())
    return path


def _rows(text: str) -> list[str]:
    return text.rstrip("\n").split("\n")


def _quoted(line: str) -> str:
    return ",".join(f'"{c}"' for c in line.split(","))


DIALECTS = {
    "bom": lambda text: "\ufeff" + text,
    "comment": lambda text: "# recorded by logger v1.2\n" + text,
    "comments": lambda text: "# logger v1.2\n#\n  # robot: x, 50 Hz\n" + text,
    "bom_comment": lambda text: "\ufeff# logger v1.2\n" + text,
    "trailing_comma": lambda text: "".join(line + ",\n" for line in _rows(text)),
    "trailing_comma_rows_only": lambda text: "".join(line + ("\n" if k == 0 else ",\n")
                                                     for k, line in enumerate(_rows(text))),
    "quoted": lambda text: "".join(_quoted(line) + "\n" for line in _rows(text)),
    "quoted_header": lambda text: "".join((_quoted(line) if k == 0 else line) + "\n"
                                          for k, line in enumerate(_rows(text))),
    "everything": lambda text: "\ufeff# logger v1.2\r\n" + "".join(_quoted(line) + ",\r\n" for line in _rows(text)),
}


def _same(a: Log, b: Log) -> None:
    assert list(a.channels) == list(b.channels)
    for k in a.channels:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def _spy_fast(monkeypatch) -> list[bool]:
    """Record whether each ``_parse_fast`` call parsed the rows (True) or left them to ``_parse_rows``."""
    calls: list[bool] = []
    real = io_csv._parse_fast

    def spy(*args, **kw):
        out = real(*args, **kw)
        calls.append(out is not None)
        return out

    monkeypatch.setattr(io_csv, "_parse_fast", spy)
    return calls


@pytest.mark.parametrize("dialect", sorted(DIALECTS))
def test_a_dialect_reads_as_the_plain_file_on_the_fast_path(plain, dialect, monkeypatch):
    path = _variant(plain, dialect, DIALECTS[dialect](plain[1]))
    calls = _spy_fast(monkeypatch)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing is left out, nothing to warn about
        _same(read_log(path), read_log(plain[0]))
    assert calls[-1] is True, "the dialect fell back to the careful path"


@pytest.mark.parametrize("dialect", sorted(DIALECTS))
def test_a_dialect_reads_as_the_plain_file_on_the_careful_path(plain, dialect, monkeypatch):
    path = _variant(plain, dialect, DIALECTS[dialect](plain[1]))
    monkeypatch.setattr(io_csv, "_parse_fast", lambda *a, **k: None)
    _same(read_log(path), read_log(plain[0]))


@pytest.mark.parametrize("careful", [False, True])
def test_quoted_and_unquoted_empty_cells_are_nan(plain, monkeypatch, careful):
    calls = _spy_fast(monkeypatch)
    if careful:
        monkeypatch.setattr(io_csv, "_parse_fast", lambda *a, **k: None)
    rows = [line.split(",") for line in _rows(plain[1])]
    rows[2][1] = ""  # sample 1, q.a: quoted below, '""'
    rows[4][2] = ""  # sample 3, q.b
    text = "".join(",".join('""' if (k, j) == (2, 1) else f'"{c}"' if c else c for j, c in enumerate(r)) + "\n"
                   for k, r in enumerate(rows))
    assert '"",' in text and ',,' in text
    log = read_log(_variant(plain, "empty", text), validate=False)
    assert calls == ([] if careful else [True])  # on the fast path, '""' is an empty cell too
    ref = read_log(plain[0])["q"].copy()
    ref[1, 0] = ref[3, 1] = np.nan
    np.testing.assert_array_equal(log["q"], ref)


def test_a_cut_last_row_is_still_an_error_with_trailing_commas(plain):
    rows = [line + "," for line in _rows(plain[1])]
    cut = rows[:-1] + [rows[-1][: rows[-1].index(",", rows[-1].index(",") + 1) + 1]]  # "t,qa," of "t,qa,qb,xz,"
    with pytest.raises(LogError, match=r"truncated file: last row \(line 7\) has 2 of 4 values"):
        read_log(_variant(plain, "cut", "\n".join(cut) + "\n"), validate=False)
    # a comma after some rows only is not the logger's habit: the rows stay as long as they are
    some = rows[:3] + _rows(plain[1])[3:]
    with pytest.raises(LogError, match=r"line 2 has 5 values, the header has 4"):
        read_log(_variant(plain, "some", "\n".join([_rows(plain[1])[0]] + some[1:]) + "\n"), validate=False)


def test_a_plain_file_whose_last_row_ends_in_an_empty_value_is_still_cut(plain):
    rows = _rows(plain[1])
    rows[-1] = rows[-1][: rows[-1].rindex(",") + 1]  # the last value cut off, the line end kept
    with pytest.raises(LogError, match=r"truncated file: last row \(line 7\) ends in an empty value"):
        read_log(_variant(plain, "cut", "\n".join(rows) + "\n"), validate=False)
    # every row ends in a comma but the header names that column: an empty column, not a trailing comma
    rows = [rows[0]] + [line[: line.rindex(",") + 1] for line in _rows(plain[1])[1:]]
    with pytest.raises(LogError, match=r"truncated file: last row \(line 7\) ends in an empty value"):
        read_log(_variant(plain, "empty_x", "\n".join(rows) + "\n"), validate=False)


def test_line_numbers_count_the_comment_lines(plain):
    rows = _rows(plain[1])
    rows[3] = rows[3].replace(rows[3].split(",")[1], "abc", 1)  # sample 2, file line 4 without comments
    text = "# one\n# two\n" + "\n".join(rows) + "\n"
    with pytest.raises(LogError, match=r"line 6 column 2: 'abc' is not a number"):
        read_log(_variant(plain, "nan", text))
    with pytest.warns(LogWarning, match=r"last row \(line 9\) has no line end"):
        log = read_log(_variant(plain, "nonl", "# one\n# two\n" + plain[1].rstrip("\n")))
    assert log.num_samples == 5


def test_comment_lines_do_not_hide_a_header_error(plain):
    with pytest.raises(LogError, match="the header's columns are separated by semicolons"):
        read_log(_variant(plain, "semi", "# logger\n" + plain[1].replace(",", ";")))
    with pytest.raises(LogError, match=r"no header row \(empty file but for comment lines"):
        read_log(_variant(plain, "only", "# logger\n# nothing logged\n"))
    rows = _rows(plain[1])
    with pytest.raises(LogError, match=r"line 3 has 1 values, the header has 4"):  # only before the header
        read_log(_variant(plain, "mid", "\n".join(rows[:2] + ["# a note"] + rows[2:]) + "\n"))


# ------------------------------------------------------------------------------------------- Parquet nulls
def _parquet(path: Path, columns: dict[str, pa.Array]) -> Path:
    table = pa.table(columns).replace_schema_metadata(
        {b"legged_tendon_meta": b'{"robot": "x", "rate_hz": 50.0, "joint_names": ["a", "b"]}'})
    pq.write_table(table, path)
    return path


def test_a_parquet_null_reads_as_nan_like_an_empty_csv_cell(plain, tmp_path):
    rows = _rows(plain[1])
    cells = rows[3].split(",")
    cells[2] = ""  # sample 2, q.b
    rows[3] = ",".join(cells)
    csv = read_log(_variant(plain, "empty", "\n".join(rows) + "\n"), validate=False)
    ref = read_log(plain[0])
    qb = ref["q"][:, 1].tolist()
    qb[2] = None
    path = _parquet(tmp_path / "null.parquet", {"time": pa.array(ref.time), "q.a": pa.array(ref["q"][:, 0]),
                                                 "q.b": pa.array(qb), "x_z": pa.array(ref["x_z"][:, 0])})
    log = read_log(path, validate=False)
    _same(log, csv)
    assert np.isnan(log["q"][2, 1]) and np.isfinite(np.delete(log["q"], 2, axis=0)).all()
    # validated, the same error as the CSV's (a NaN is not a stored value); the workbench fills it
    with pytest.raises(LogError) as from_csv:
        validate_log(csv, source="f")
    with pytest.raises(LogError) as from_parquet:
        validate_log(log, source="f")
    assert str(from_parquet.value) == str(from_csv.value)
    filled, dropped = fill_dropouts(log)
    assert dropped.tolist() == [False, False, True, False, False, False]
    assert filled["q"][2, 1] == pytest.approx(0.5 * (ref["q"][1, 1] + ref["q"][3, 1]))


def test_integer_and_boolean_parquet_columns_with_nulls_are_float_nan(tmp_path):
    path = _parquet(tmp_path / "ints.parquet", {
        "time": pa.array([0.0, 0.02, 0.04]),
        "x_count": pa.array([3, None, -7], type=pa.int32()),
        "x_flag": pa.array([True, False, None]),
        "x_lost": pa.nulls(3),  # a sensor that never answered: all NaN, as an all-empty CSV column
        "x_whole": pa.array([1, 2, 3], type=pa.int64()),
    })
    log = read_log(path, validate=False)
    np.testing.assert_array_equal(log["x_count"][:, 0], [3.0, np.nan, -7.0])
    np.testing.assert_array_equal(log["x_flag"][:, 0], [1.0, 0.0, np.nan])
    assert np.isnan(log["x_lost"]).all()
    np.testing.assert_array_equal(log["x_whole"][:, 0], [1.0, 2.0, 3.0])
    assert all(a.dtype == np.float64 for a in log.channels.values())
    with pytest.raises(LogError, match="column 'x_text' has non-numeric type string"):
        read_log(_parquet(tmp_path / "text.parquet", {"time": pa.array([0.0, 0.02]), "x_text": pa.array(["a", None])}))


# ------------------------------------------------------------------------------------ float32 time stamps
F32_HINT = "time looks like float32 at {} s (resolution {} s): store time as float64 or relative to the log's start"


def _timed(t: np.ndarray, rate: float = 500.0) -> Log:
    return Log({"time": t, "q": np.zeros((t.size, 2))}, {"robot": "x", "rate_hz": rate, "joint_names": NAMES})


def test_float32_epoch_time_is_named_in_the_duplicated_time_error(tmp_path):
    t = (1.7e9 + np.arange(100) / 500.0).astype(np.float32).astype(np.float64)  # 1.7e9 s: float32 steps of 128 s
    path = write_log(_timed(t), tmp_path / "epoch.csv", validate=False)
    with pytest.raises(LogError) as info:
        read_log(path)
    msg = str(info.value)
    assert "\n" not in msg and "channel 'time' sample 1: duplicated time 1.7e+09 s after 1.7e+09 s" in msg
    assert msg.endswith("(time must be strictly increasing); " + F32_HINT.format("1.7e9", "128"))
    # time from boot in float32: 1e5 s has a resolution of 2**-7 s, coarser than 500 Hz's 2 ms
    boot = (1e5 + np.arange(100) / 500.0).astype(np.float32).astype(np.float64)
    with pytest.raises(LogError, match=r"duplicated time .*; " + F32_HINT.format("1e5", "0.00781").replace("(", r"\(")
                       .replace(")", r"\)")):
        validate_log(_timed(boot))


@pytest.mark.parametrize("case", ["float64 epoch", "float32 but fine resolution", "float32 epoch decreasing"])
def test_no_float32_hint_where_float32_is_not_the_cause(case):
    if case == "float64 epoch":  # a logger that wrote one stamp twice, with float64 epoch time
        t = 1.7e9 + np.arange(100) / 500.0
        t[50] = t[49]
    elif case == "float32 but fine resolution":  # float32 values near 0.1 s: 7e-9 s resolution, not the cause
        t = (np.arange(100) / 500.0).astype(np.float32).astype(np.float64)
        t[50] = t[49]
    else:  # float32 rounding keeps the order: a decreasing stamp is not its doing (1 ulp = 128 s > 100 s period)
        t = (1.7e9 + np.arange(100) * 128.0).astype(np.float32).astype(np.float64)
        t[50] = t[48]
    with pytest.raises(LogError, match="sample 50: (duplicated|decreasing)") as info:
        validate_log(_timed(t, 500.0 if case != "float32 epoch decreasing" else 0.01))
    assert "float32" not in str(info.value) and str(info.value).endswith("(time must be strictly increasing)")
