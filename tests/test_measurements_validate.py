"""Validation: every error path of ``validate_log`` and malformed files of every format are rejected
with one-line LogErrors naming file, channel and (where relevant) the sample index."""

from __future__ import annotations

import json
import math
import zipfile
from pathlib import Path

import h5py
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from legged_tendon.measurements import Log, LogError, make_meta, read_log, validate_log, write_log

T, RATE, D = 50, 50.0, 10
SIZES = {"base_pos": 3, "base_quat": 4, "base_lin_vel": 3, "base_ang_vel": 3, "foot_force": 2, "contact": 2}
PER_JOINT = ("q", "qd", "m_pos", "m_vel", "m_target", "q_target", "tau_cmd", "tau_m", "tau_j", "tau_j_safe",
             "tau_m_bound", "actions")


def full_channels(seed: int = 0) -> dict[str, np.ndarray]:
    """Every schema channel with plausible values (angles < 1 rad, speeds < 5 rad/s, unit quaternions)."""
    rng = np.random.default_rng(seed)
    ch = {"time": np.arange(T) / RATE}
    for name in PER_JOINT:
        ch[name] = rng.uniform(-1.0, 1.0, size=(T, D))
    for name, w in SIZES.items():
        ch[name] = rng.uniform(-1.0, 1.0, size=(T, w))
    quat = rng.normal(size=(T, 4))
    ch["base_quat"] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    ch["contact"] = rng.integers(0, 2, size=(T, 2)).astype(float)
    ch["foot_force"] = rng.uniform(0.0, 300.0, size=(T, 2))
    return ch


def good_log(**meta_kw) -> Log:
    return Log(full_channels(), make_meta("tendon_biped", RATE, **meta_kw))


def with_channel(name: str, value) -> Log:
    ch = full_channels()
    ch[name] = value
    return Log(ch, make_meta("tendon_biped", RATE))


def raises(log: Log, *fragments: str, required=None, source: str = "run.npz") -> str:
    """validate_log raises one LogError line that contains every fragment; returns the message."""
    with pytest.raises(LogError) as info:
        validate_log(log, required=required, source=source)
    msg = str(info.value)
    assert "\n" not in msg
    for frag in fragments:
        assert frag in msg, f"{frag!r} not in {msg!r}"
    return msg


# ------------------------------------------------------------------------------ valid logs pass
def test_good_log_passes():
    validate_log(good_log(), required=["q", "qd", "m_pos", "m_vel", "tau_cmd"], source="x")
    validate_log(Log({"time": [0.0]}, make_meta("r", 10.0)))  # one sample: no rate check possible
    ch = full_channels()
    ch["x_temperature"] = np.zeros((T, 3))
    validate_log(Log(ch, make_meta("r", RATE)), required=["x_temperature"])


def test_message_uses_log_when_no_source():
    log = good_log()
    del log.meta["robot"]
    with pytest.raises(LogError, match=r"^log: metadata missing 'robot'"):
        validate_log(log)


# ---------------------------------------------------------------------------------- channels
def test_missing_required_channel():
    raises(Log({"q": np.zeros((3, 10))}, make_meta("r", RATE)), "run.npz", "missing required channel 'time'")
    log = good_log().subset(["q"])
    raises(log, "missing required channel 'qd'", required=["q", "qd"])
    raises(log, "'foo' is not a schema channel", required=["foo"])
    raises(log, "missing required channel 'qd'", required="qd")  # a single name, not its letters


def test_unknown_channel():
    msg = raises(with_channel("joint_pos", np.zeros((T, 10))), "unknown channel 'joint_pos'", "x_")
    assert msg.startswith("run.npz: ")


@pytest.mark.parametrize("name,width,expect", [("q", 9, "D = 10 joints"), ("base_quat", 3, "4 columns"),
                                               ("contact", 1, "2 columns")])
def test_wrong_width(name, width, expect):
    raises(with_channel(name, np.zeros((T, width))), f"channel {name!r} has width {width}", expect)


def test_time_must_be_1d_and_channels_2d():
    log = good_log()
    log.channels["time"] = np.zeros((T, 1))  # bypassing the constructor
    raises(log, "'time' must be 1-D")
    log = good_log()
    log.channels["q"] = np.zeros(T)
    raises(log, "'q' must be 2-D")


def test_mismatched_lengths():
    raises(with_channel("qd", np.zeros((T - 1, 10))), "'qd' has 49 samples but 'time' has 50", "truncated")


def test_no_samples():
    ch = {k: v[:0] for k, v in full_channels().items()}
    raises(Log(ch, make_meta("r", RATE)), "no samples")


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_first_index(bad):
    q = full_channels()["q"]
    q[7, 3] = bad
    q[9, 0] = np.nan
    raises(with_channel("q", q), "channel 'q' sample 7 (left_knee_pitch, t = 0.14 s)", "NaN/inf")


def test_non_finite_time_reported_before_other_channels():
    ch = full_channels()
    ch["time"][4] = np.nan
    ch["q"][1, 1] = np.nan
    raises(Log(ch, make_meta("r", RATE)), "channel 'time' sample 4", "NaN/inf")


def test_non_finite_fixed_width_column_named():
    f = full_channels()["foot_force"]
    f[11, 1] = np.inf
    raises(with_channel("foot_force", f), "'foot_force' sample 11 (right, t = 0.22 s)")


def test_duplicated_time():
    t = np.arange(T) / RATE
    t[6] = t[5]
    raises(with_channel("time", t), "channel 'time' sample 6", "duplicated")


def test_non_monotonic_time():
    t = np.arange(T) / RATE
    t[21] = t[19] - 0.001  # 0.379 s after 0.40 s
    t[23] = t[10]
    raises(with_channel("time", t), "channel 'time' sample 21", "non-monotonic")


# ---------------------------------------------------------------------------------- plausibility
def test_degrees_instead_of_radians():
    q = np.degrees(full_channels()["q"])
    q[:3] = 0.5  # first offending sample somewhere after 3
    first = int(np.flatnonzero((np.abs(q) > 2 * math.pi).any(axis=1))[0])
    raises(with_channel("q", q), "channel 'q'", f"sample {first}", "degrees given instead of radians?")
    qt = full_channels()["q_target"]
    qt[12, 9] = 7.0
    raises(with_channel("q_target", qt), "'q_target' sample 12 (right_ankle_pitch, t = 0.24 s)", "2*pi rad")


def test_joint_angle_just_inside_2pi_passes():
    q = full_channels()["q"]
    q[0, 0] = 6.28  # < 2*pi
    validate_log(with_channel("q", q))


def test_velocity_too_large():
    qd = full_channels()["qd"]
    qd[30, 2] = -250.0
    raises(with_channel("qd", qd), "'qd' sample 30 (left_hip_yaw, t = 0.6 s)", "200 rad/s", "degrees/s given instead of rad/s?")
    w = full_channels()["base_ang_vel"]
    w[2, 2] = 300.0
    raises(with_channel("base_ang_vel", w), "'base_ang_vel' sample 2 (z, t = 0.04 s)")


def test_quaternion_norm():
    quat = full_channels()["base_quat"]
    quat[8] *= 1.02
    raises(with_channel("base_quat", quat), "'base_quat' sample 8 (t = 0.16 s)", "norm 1.02")
    short = full_channels()["base_quat"]
    short[3] *= 0.97  # too short is as wrong as too long
    raises(with_channel("base_quat", short), "'base_quat' sample 3 (t = 0.06 s)", "norm 0.97")
    ok = full_channels()["base_quat"]
    ok[8] *= 1.005  # within 1e-2
    ok[9] *= 0.995
    validate_log(with_channel("base_quat", ok))


def test_contact_must_be_binary():
    c = full_channels()["contact"]
    c[4, 0] = 0.5
    raises(with_channel("contact", c), "'contact' sample 4 (left, t = 0.08 s)", "expected 0 or 1")


# ---------------------------------------------------------------------------------- metadata
@pytest.mark.parametrize("key", ["robot", "rate_hz", "joint_names"])
def test_metadata_missing_required_key(key):
    log = good_log()
    del log.meta[key]
    raises(log, f"metadata missing {key!r}")


@pytest.mark.parametrize("key,value,frag", [
    ("robot", "", "'robot' must be a non-empty string"),
    ("rate_hz", -5.0, "'rate_hz' must be a positive finite number"),
    ("rate_hz", "50", "'rate_hz' must be a positive finite number"),
    ("rate_hz", True, "'rate_hz' must be a positive finite number"),
    ("joint_names", [], "'joint_names' must be a non-empty list"),
    ("joint_names", ["a", "a"], "duplicate entry 'a'"),
    ("joint_names", ["a,b"], "without commas"),
    ("schema_version", 2, "schema_version 2 is not supported"),
    ("source", 3, "'source' must be of type str"),
    ("hidden_effect", "friction", "'hidden_effect' must be of type dict"),
])
def test_metadata_bad_values(key, value, frag):
    log = good_log()
    log.meta[key] = value
    raises(log, frag)


def test_metadata_nan_rate_is_not_serialisable():
    log = good_log()
    log.meta["rate_hz"] = float("nan")
    raises(log, "run.npz: metadata is not JSON-serialisable")


def test_metadata_quaternion_convention():
    log = good_log(conventions={"quaternion": "wxyz"})
    raises(log, "conventions.quaternion is 'wxyz'")


def test_metadata_declared_units_must_be_si():
    log = good_log(units={"q": "deg"})
    raises(log, "channel 'q': metadata unit 'deg'", "'rad'")
    validate_log(good_log(units={"q": "rad", "x_t": "degC"}))


def test_joint_names_length_sets_D():
    log = good_log()
    log.meta["joint_names"] = log.meta["joint_names"][:5]
    raises(log, "has width 10, expected D = 5 joints")


@pytest.mark.parametrize("rate,ok", [(52.0, True), (47.7, True), (53.0, False), (25.0, False), (100.0, False)])
def test_rate_consistent_with_median_step(rate, ok):
    log = good_log()  # dt = 0.02 s
    log.meta["rate_hz"] = rate
    if ok:
        validate_log(log)
    else:
        raises(log, f"rate_hz = {rate:g} Hz is inconsistent", "median time step 0.02 s", "> 5 %")


@pytest.mark.parametrize("factor, unit", [(1e3, "ms"), (1e6, "us")])
def test_time_in_another_unit_is_named(factor, unit):
    log = good_log()
    raises(with_channel("time", log.time * factor), "is inconsistent", f"time in {unit} instead of s?")
    assert "instead of s" not in raises(with_channel("time", log.time * 7.0), "is inconsistent")  # no false hint


def test_rate_uses_median_not_mean():
    t = np.arange(T) / RATE
    t[25:] += 1.0  # one 1 s gap (a pause in logging) leaves the median step at 0.02 s
    validate_log(with_channel("time", t))


def test_validate_does_not_modify_log():
    log = good_log()
    before = {k: v.copy() for k, v in log.channels.items()}
    meta = json.dumps(log.meta, sort_keys=True)
    validate_log(log)
    assert json.dumps(log.meta, sort_keys=True) == meta
    for k, v in before.items():
        np.testing.assert_array_equal(log.channels[k], v)


# ------------------------------------------------------------------------------ malformed files
def _meta_json() -> str:
    return json.dumps(make_meta("tendon_biped", RATE))


def _read_raises(path: Path, *fragments: str, **kw) -> str:
    with pytest.raises(LogError) as info:
        read_log(path, **kw)
    msg = str(info.value)
    assert "\n" not in msg and str(path) in msg, msg
    for frag in fragments:
        assert frag in msg, f"{frag!r} not in {msg!r}"
    return msg


@pytest.mark.parametrize("suffix", [".npz", ".csv", ".h5", ".hdf5", ".parquet", ".mcap"])
def test_zero_byte_file(tmp_path, suffix):
    p = tmp_path / f"empty{suffix}"
    p.write_bytes(b"")
    kw = {"topic_map": {"q": {"topic": "/j", "field": "position"}}} if suffix == ".mcap" else {}
    _read_raises(p, "empty file (0 bytes", **kw)


def test_missing_file_and_bad_suffix(tmp_path):
    _read_raises(tmp_path / "nope.npz", "file not found")
    p = tmp_path / "log.txt"
    p.write_text("x")
    _read_raises(p, "cannot read .txt files")


def _write_csv(path: Path, header: str, rows: list[str], meta: str | None = None) -> None:
    path.write_text(header + "\n" + "".join(r + "\n" for r in rows))
    if meta is not None:
        Path(str(path) + ".meta.json").write_text(meta)


def test_csv_truncated_last_row(tmp_path):
    p = tmp_path / "run.csv"
    p.write_text("time,x_a,x_b\n0.0,1,2\n0.02,3,4\n0.04,5")  # cut mid-row, no final newline
    Path(str(p) + ".meta.json").write_text(_meta_json())
    _read_raises(p, "truncated file: last row (line 4) has 2 of 3 values")
    p.write_text("time,x_a,x_b\n0.0,1,2\n0.02,3,")  # cut right after a separator
    _read_raises(p, "truncated file: last row (line 3) ends in an empty value")


@pytest.mark.parametrize("sep, name", [(";", "semicolons"), ("\t", "tabs")])
def test_csv_with_another_separator_is_named(tmp_path, sep, name):
    p = tmp_path / "run.csv"
    _write_csv(p, sep.join(["time", "x_a", "x_b"]), [sep.join(["0.0", "1", "2"]), sep.join(["0.02", "3", "4"])],
               _meta_json())
    _read_raises(p, f"the header's columns are separated by {name}; this reader expects commas")


def test_csv_cut_inside_its_last_number(tmp_path):
    """A file cut inside the last value of its last row has all its fields (37.31 cut to 3 parses): a last row
    without a line end is left out with a warning naming the file, the line and the value (never read as 3.0);
    the file is not changed; a file whose only data row has no line end is refused."""
    from legged_tendon.measurements import LogWarning

    p = tmp_path / "run.csv"
    Path(str(p) + ".meta.json").write_text(_meta_json())
    whole = "time,x_a,x_b\n0.0,1.5,2.25\n0.02,3.5,37.31\n"
    p.write_text(whole)
    np.testing.assert_array_equal(read_log(p).channels["x_b"][:, 0], [2.25, 37.31])
    for text, value in ((whole[:-5], "'3'"), (whole[:-1], "'37.31'"),  # cut "...,37.31\n" -> "...,3"; no newline
                        (whole.replace("\n", "\r\n")[:-6], "'3'")):  # Windows line ends, cut the same way
        p.write_bytes(text.encode())
        with pytest.warns(LogWarning, match=r"run.csv: truncated file\? last row \(line 3\) has no line end") as rec:
            log = read_log(p)
        assert value in str(rec[0].message) and "left out (1 rows read" in str(rec[0].message)
        np.testing.assert_array_equal(log.channels["x_b"][:, 0], [2.25])  # the cut row is not read as 3.0
        assert p.read_bytes() == text.encode()  # the file is untouched
    p.write_text("time,x_a,x_b\n0.0,1.5,2.2")  # the only data row: nothing would be left
    _read_raises(p, "(line 2) has no line end", "'2.2'", "add one if the file is complete")


def test_csv_row_errors(tmp_path):
    p = tmp_path / "run.csv"
    _write_csv(p, "time,x_a", ["0.0,1", "0.02,1,9", "0.04,2"], _meta_json())
    _read_raises(p, "line 3 has 3 values, the header has 2")
    _write_csv(p, "time,x_a", ["0.0,1", "", "0.04,2"], _meta_json())
    _read_raises(p, "line 3 is empty")
    _write_csv(p, "time,x_a", ["0.0,1", "0.02,abc"], _meta_json())
    _read_raises(p, "line 3 column 2: 'abc' is not a number")


def test_csv_header_errors(tmp_path):
    p = tmp_path / "run.csv"
    cases = [
        ("time,x_a,x_a", "duplicated column 'x_a'"),
        ("time,q", "column 'q' needs a component suffix"),
        ("time,base_pos.x,base_pos.y", "'base_pos' is missing column(s) base_pos.z"),
        ("time,base_pos.x,base_pos.y,base_pos.z,base_pos.w", "unknown column 'base_pos.w'"),
        ("time.s,x_a", "time must be one column named 'time'"),
    ]
    for header, frag in cases:
        n = header.count(",") + 1
        _write_csv(p, header, [",".join(["0"] * n)], _meta_json())
        _read_raises(p, frag)


def test_csv_unknown_channel_and_missing_time(tmp_path):
    p = tmp_path / "run.csv"
    _write_csv(p, "time,joint.a", ["0,1"], _meta_json())
    _read_raises(p, "unknown channel 'joint'")
    _write_csv(p, "x_a", ["1"], _meta_json())
    _read_raises(p, "missing required channel 'time'")


def test_csv_sidecar_problems(tmp_path):
    p = tmp_path / "run.csv"
    _write_csv(p, "time,x_a", ["0,1", "0.02,2"])
    _read_raises(p, "metadata sidecar run.csv.meta.json not found", "--column-map")
    side = Path(str(p) + ".meta.json")
    side.write_text("{\"robot\": ")
    with pytest.raises(LogError, match="metadata is not valid JSON"):
        read_log(p)
    side.write_text("[1, 2]")
    with pytest.raises(LogError, match="metadata must be a JSON object"):
        read_log(p)
    side.write_text(json.dumps({"robot": "r", "rate_hz": 50.0}))
    with pytest.raises(LogError, match="run.csv.meta.json: metadata missing 'joint_names'"):
        read_log(p)
    side.write_text(json.dumps({"joint_names": ["a"], "rate_hz": 50.0}))
    _read_raises(p, "metadata missing 'robot'")


def test_csv_degrees_rejected_with_file_name(tmp_path):
    p = tmp_path / "deg.csv"
    names = make_meta("r", RATE)["joint_names"]
    header = "time," + ",".join(f"q.{n}" for n in names)
    rows = [f"{k / RATE!r}," + ",".join(["45.0"] * 10) for k in range(5)]
    _write_csv(p, header, rows, _meta_json())
    _read_raises(p, "channel 'q' sample 0 (left_hip_pitch, t = 0 s)", "degrees given instead of radians?")


def test_npz_that_fails_to_unzip(tmp_path):
    good = write_log(good_log(), tmp_path / "good.npz")
    data = good.read_bytes()
    p = tmp_path / "cut.npz"
    p.write_bytes(data[: len(data) // 2])
    _read_raises(p, "cannot read NPZ (truncated or corrupt?)")
    p.write_bytes(b"not a zip at all")
    _read_raises(p, "cannot read NPZ")


def test_npz_corrupt_member_detected(tmp_path):
    good = write_log(good_log(), tmp_path / "good.npz")
    data = bytearray(good.read_bytes())
    with zipfile.ZipFile(good) as z:
        info = z.getinfo("q.npy")
    start = info.header_offset + 30 + len(info.filename) + 200  # inside q's data
    data[start:start + 8] = b"\xff" * 8
    p = tmp_path / "bad.npz"
    p.write_bytes(bytes(data))
    _read_raises(p, "cannot read NPZ", "BadZipFile")  # zip CRC mismatch


def test_npz_without_meta_or_with_objects(tmp_path):
    p = tmp_path / "nometa.npz"
    np.savez(p, time=np.arange(3.0))
    _read_raises(p, "no '__meta__' entry")
    p2 = tmp_path / "strings.npz"
    np.savez(p2, time=np.array(["a", "b"]), __meta__=np.array(_meta_json()))
    _read_raises(p2, "channel 'time' has non-numeric dtype")


def test_hdf5_datasets_of_different_lengths(tmp_path):
    p = tmp_path / "short.h5"
    with h5py.File(p, "w") as f:
        f.create_dataset("time", data=np.arange(T) / RATE)
        f.create_dataset("q", data=np.zeros((T - 10, 10)))
        f.attrs["meta"] = _meta_json()
    _read_raises(p, "channel 'q' has 40 samples but 'time' has 50", "truncated")


def test_hdf5_truncated_and_structure(tmp_path):
    good = write_log(good_log(), tmp_path / "good.h5")
    data = good.read_bytes()
    p = tmp_path / "cut.h5"
    p.write_bytes(data[: len(data) - 1000])
    _read_raises(p, "cannot open HDF5 (truncated or corrupt?)")
    p2 = tmp_path / "group.h5"
    with h5py.File(p2, "w") as f:
        f.create_dataset("time", data=np.arange(3.0))
        f.create_group("robot")
        f.attrs["meta"] = _meta_json()
    _read_raises(p2, "'robot' is a group")
    p3 = tmp_path / "nometa.h5"
    with h5py.File(p3, "w") as f:
        f.create_dataset("time", data=np.arange(3.0))
    _read_raises(p3, "no root attribute 'meta'")


def test_parquet_truncated_and_structure(tmp_path):
    good = write_log(good_log(), tmp_path / "good.parquet")
    data = good.read_bytes()
    p = tmp_path / "cut.parquet"
    p.write_bytes(data[: len(data) - 100])
    _read_raises(p, "cannot read Parquet (truncated or corrupt?)")
    p2 = tmp_path / "nometa.parquet"
    pq.write_table(pa.table({"time": [0.0, 0.02]}), p2)
    _read_raises(p2, "no schema metadata 'legged_tendon_meta'")
    p3 = tmp_path / "null.parquet"
    tab = pa.table({"time": [0.0, 0.02, 0.04], "x_a": [1.0, None, 2.0]})
    pq.write_table(tab.replace_schema_metadata({b"legged_tendon_meta": _meta_json().encode()}), p3)
    _read_raises(p3, "channel 'x_a' sample 1 (0, t = 0.02 s) is nan")  # a null is a dropout, as in a CSV (read validated: an error)
    p4 = tmp_path / "text.parquet"
    tab = pa.table({"time": [0.0, 0.02], "x_a": ["a", "b"]})
    pq.write_table(tab.replace_schema_metadata({b"legged_tendon_meta": _meta_json().encode()}), p4)
    _read_raises(p4, "column 'x_a' has non-numeric type")


def test_read_without_validation_still_rejects_structure_but_not_content(tmp_path):
    p = tmp_path / "nan.h5"
    with h5py.File(p, "w") as f:
        f.create_dataset("time", data=np.array([0.0, 0.02, np.nan]))
        f.attrs["meta"] = _meta_json()
    _read_raises(p, "channel 'time' sample 2", "NaN/inf")
    log = read_log(p, validate=False)
    assert np.isnan(log.time[2])
    cut = tmp_path / "cut.h5"
    cut.write_bytes(p.read_bytes()[:100])
    with pytest.raises(LogError, match="cannot open HDF5"):
        read_log(cut, validate=False)


def test_required_passed_through_read(tmp_path):
    p = write_log(good_log().subset(["q"]), tmp_path / "q.npz")
    read_log(p, required=["q"])
    _read_raises(p, "missing required channel 'm_pos'", required=["q", "m_pos"])
