"""Readers and writers: round trips for every format, the documented file layouts, atomic no-clobber
writes, the never-modify property of readers and the MCAP reader with a topic map."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import h5py
import numpy as np
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from legged_tendon.measurements import BIPED_JOINT_NAMES, Log, LogError, make_meta, read_log, write_log

T, RATE, D = 40, 50.0, 10
FORMATS = [".npz", ".csv", ".h5", ".hdf5", ".parquet"]
PER_JOINT = ("q", "qd", "m_pos", "m_vel", "m_target", "q_target", "tau_cmd", "tau_m", "tau_j", "tau_j_safe",
             "tau_m_bound", "actions")
SIZES = {"base_pos": 3, "base_quat": 4, "base_lin_vel": 3, "base_ang_vel": 3, "foot_force": 2, "contact": 2}


def full_log(seed: int = 1) -> Log:
    """All schema channels plus two extras; values chosen to have long decimal expansions."""
    rng = np.random.default_rng(seed)
    ch: dict[str, np.ndarray] = {"time": np.arange(T) / RATE + 1e-3 / 3}
    for name in PER_JOINT:
        ch[name] = rng.uniform(-1.0, 1.0, size=(T, D)) / 3.0
    for name, w in SIZES.items():
        ch[name] = rng.normal(size=(T, w)) * 7.0
    quat = rng.normal(size=(T, 4))
    ch["base_quat"] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    ch["contact"] = rng.integers(0, 2, size=(T, 2)).astype(float)
    raw = rng.normal(size=(T, 3)) * 10.0 ** rng.integers(-300, 300, size=(T, 3))
    raw[0] = [5e-324, -0.0, 1.7976931348623157e308]
    ch["x_raw"] = raw
    ch["x_scalar"] = rng.normal(size=(T, 1))
    meta = make_meta("tendon_biped", RATE, source="play", task="jump", env_index=3,
                     hidden_effect={"name": "coulomb_friction", "value": [0.5] * 10},
                     units={"x_raw": "1", "x_scalar": "K"})
    return Log(ch, meta)


def assert_bit_equal(a: Log, b: Log) -> None:
    assert set(a.channels) == set(b.channels)
    for name, arr in a.channels.items():
        other = b.channels[name]
        assert other.dtype == np.float64 and other.shape == arr.shape, name
        assert np.array_equal(arr.view(np.uint64), other.view(np.uint64)), name


def snapshot(folder: Path) -> dict[str, tuple[bytes, int]]:
    return {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(folder.iterdir())}


# ------------------------------------------------------------------------------------ round trips
@pytest.mark.parametrize("suffix", FORMATS)
def test_round_trip_bit_exact(tmp_path, suffix):
    log = full_log()
    path = write_log(log, tmp_path / f"run{suffix}")
    assert path == tmp_path / f"run{suffix}"
    back = read_log(path, required=list(PER_JOINT) + list(SIZES))
    assert_bit_equal(log, back)
    for key in ("robot", "rate_hz", "joint_names", "source", "task", "env_index", "hidden_effect", "conventions"):
        assert back.meta[key] == log.meta[key], key
    assert back.meta["schema_version"] == 1
    assert back.meta["units"]["q"] == "rad" and back.meta["units"]["tau_cmd"] == "N*m"
    assert back.meta["units"]["time"] == "s" and back.meta["units"]["x_scalar"] == "K"
    assert set(back.meta["units"]) == set(log.channels)


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
@settings(max_examples=25, deadline=None, database=None)
@given(values=arrays(np.float64, (6, 2), elements=st.floats(allow_nan=True, allow_infinity=True)))
def test_flat_formats_keep_any_float(tmp_path_factory, suffix, values):
    log = Log({"time": np.arange(6) / RATE, "x_v": values}, make_meta("r", RATE))
    path = write_log(log, tmp_path_factory.mktemp("h") / f"v{suffix}", validate=False)
    back = read_log(path, validate=False).channels["x_v"]
    finite = ~np.isnan(values)
    assert np.array_equal(np.isnan(back), ~finite)
    assert np.array_equal(back[finite].view(np.uint64), values[finite].view(np.uint64))


# ---------------------------------------------------------------------------------- file layouts
def test_csv_layout(tmp_path):
    log = full_log().subset(["q", "base_quat", "contact", "x_raw", "x_scalar"])
    path = write_log(log, tmp_path / "run.csv")
    lines = path.read_text().splitlines()
    expected = (["time"] + [f"q.{n}" for n in BIPED_JOINT_NAMES] + ["base_quat.x", "base_quat.y", "base_quat.z",
                "base_quat.w", "contact.left", "contact.right", "x_raw.0", "x_raw.1", "x_raw.2", "x_scalar"])
    assert lines[0].split(",") == expected
    assert len(lines) == T + 1
    first = [float(v) for v in lines[1].split(",")]
    assert first[0] == log.time[0] and first[1:11] == list(log.channels["q"][0])
    side = json.loads((tmp_path / "run.csv.meta.json").read_text())
    assert side["robot"] == "tendon_biped" and side["units"]["base_quat"] == "1"


def test_csv_written_by_hand_with_permuted_columns(tmp_path):
    names = list(BIPED_JOINT_NAMES)
    order = names[::-1]
    q = np.arange(3 * 10, dtype=float).reshape(3, 10) / 100.0  # q[k, j] = (10 k + j) / 100
    rows = [",".join([repr(k / 100.0)] + [repr(float(q[k, names.index(n)])) for n in order] + ["1", "0"])
            for k in range(3)]
    path = tmp_path / "hw.csv"
    path.write_text("time," + ",".join(f"q.{n}" for n in order) + ",contact.right,contact.left\n"
                    + "\r\n".join(rows) + "\r\n")  # Windows line ends too
    Path(str(path) + ".meta.json").write_text(json.dumps({"robot": "tendon_biped", "rate_hz": 100.0,
                                                          "joint_names": names}))
    log = read_log(path)
    np.testing.assert_array_equal(log.channels["q"], q)
    np.testing.assert_array_equal(log.channels["contact"], [[0.0, 1.0]] * 3)
    np.testing.assert_array_equal(log.time, [0.0, 0.01, 0.02])


def test_npz_layout(tmp_path):
    log = full_log()
    path = write_log(log, tmp_path / "run.npz")
    with np.load(path, allow_pickle=False) as z:
        assert set(z.files) == set(log.channels) | {"__meta__"}
        assert z["q"].shape == (T, D) and z["time"].shape == (T,)
        assert json.loads(str(z["__meta__"]))["robot"] == "tendon_biped"


def test_hdf5_layout(tmp_path):
    log = full_log()
    path = write_log(log, tmp_path / "run.h5")
    with h5py.File(path, "r") as f:
        assert set(f.keys()) == set(log.channels)
        assert f["base_quat"].shape == (T, 4) and f["base_quat"].dtype == np.float64
        assert json.loads(f.attrs["meta"])["joint_names"] == list(BIPED_JOINT_NAMES)


def test_parquet_layout(tmp_path):
    log = full_log().subset(["q", "foot_force"])
    path = write_log(log, tmp_path / "run.parquet")
    table = pq.read_table(path)
    assert table.column_names == (["time"] + [f"q.{n}" for n in BIPED_JOINT_NAMES]
                                  + ["foot_force.left", "foot_force.right"])
    meta = json.loads(table.schema.metadata[b"legged_tendon_meta"])
    assert meta["rate_hz"] == RATE
    np.testing.assert_array_equal(table.column("foot_force.right").to_numpy(), log.channels["foot_force"][:, 1])


# --------------------------------------------------------------------------------------- writers
@pytest.mark.parametrize("suffix", FORMATS)
def test_refuses_to_overwrite(tmp_path, suffix):
    path = write_log(full_log(1), tmp_path / f"run{suffix}")
    before = snapshot(tmp_path)
    with pytest.raises(LogError, match="file exists .*overwrite=True"):
        write_log(full_log(2), path)
    assert snapshot(tmp_path) == before
    write_log(full_log(2), path, overwrite=True)
    assert_bit_equal(read_log(path), full_log(2))
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_csv_refuses_when_only_sidecar_exists(tmp_path):
    (tmp_path / "run.csv.meta.json").write_text("{}")
    with pytest.raises(LogError, match="run.csv.meta.json: file exists"):
        write_log(full_log(), tmp_path / "run.csv")
    assert not (tmp_path / "run.csv").exists()


def test_failed_write_leaves_nothing(tmp_path, monkeypatch):
    from legged_tendon.measurements import io_npz

    def broken(log, tmp, meta):
        Path(tmp).write_bytes(b"partial")
        raise RuntimeError("disk full")

    path = write_log(full_log(1), tmp_path / "old.npz")
    monkeypatch.setattr(io_npz, "write_npz", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        write_log(full_log(2), tmp_path / "new.npz")
    with pytest.raises(RuntimeError, match="disk full"):
        write_log(full_log(2), path, overwrite=True)
    monkeypatch.undo()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.npz"]
    assert_bit_equal(read_log(path), full_log(1))


def test_writer_validates_unless_told_not_to(tmp_path):
    bad = full_log()
    bad.channels["q"][5, 0] = np.nan
    with pytest.raises(LogError, match=r"bad.h5: channel 'q' sample 5"):
        write_log(bad, tmp_path / "bad.h5")
    assert not list(tmp_path.iterdir())
    write_log(bad, tmp_path / "bad.h5", validate=False)
    assert np.isnan(read_log(tmp_path / "bad.h5", validate=False).channels["q"][5, 0])


@pytest.mark.parametrize("suffix", FORMATS)
def test_writer_never_rewrites_a_declared_unit(tmp_path, suffix):
    """validate=False writes what the log says: units.q = "deg" stays "deg" in the file (provenance kept), and
    reading it back with validation refuses it naming the channel and both units."""
    log = full_log().subset(["q", "qd"])
    log.meta["units"] = {"q": "deg", "qd": "rad/s"}
    with pytest.raises(LogError, match="'q': metadata unit 'deg' but the schema requires 'rad'"):
        write_log(log, tmp_path / f"refused{suffix}")  # validating writer: refused, nothing written
    assert not list(tmp_path.iterdir())
    path = write_log(log, tmp_path / f"deg{suffix}", validate=False)
    back = read_log(path, validate=False)
    assert back.meta["units"] == {"time": "s", "q": "deg", "qd": "rad/s"}
    assert log.meta["units"] == {"q": "deg", "qd": "rad/s"}  # the input log untouched
    with pytest.raises(LogError, match=r"channel 'q': metadata unit 'deg' but the schema requires 'rad'"):
        read_log(path)


def test_writer_argument_errors(tmp_path):
    with pytest.raises(LogError, match="cannot write .mcap"):
        write_log(full_log(), tmp_path / "run.mcap")
    with pytest.raises(LogError, match="cannot write .json"):
        write_log(full_log(), tmp_path / "run.json")
    with pytest.raises(LogError, match="does not exist"):
        write_log(full_log(), tmp_path / "missing" / "run.npz")
    with pytest.raises(LogError, match="expected a Log"):
        write_log({"time": [0.0]}, tmp_path / "run.npz")
    with pytest.raises(LogError, match="topic_map applies to .mcap"):
        read_log(write_log(full_log(), tmp_path / "run.npz"), topic_map={})


def test_cannot_name_columns_of_wrong_width(tmp_path):
    log = full_log().subset(["q"])
    log.channels["q"] = log.channels["q"][:, :9]
    with pytest.raises(LogError, match="'q' has width 9 but 10 components"):
        write_log(log, tmp_path / "w.csv", validate=False)


# ------------------------------------------------------------------------------ never modify input
@pytest.mark.parametrize("suffix", FORMATS)
def test_readers_never_modify_input(tmp_path, suffix):
    path = write_log(full_log().subset(["q", "qd"]), tmp_path / f"run{suffix}")
    os.utime(path, ns=(1_000_000_000, 1_000_000_000))  # an old mtime, so a rewrite would show
    before = snapshot(tmp_path)
    log = read_log(path)
    log.channels["q"][:] = 0.0  # the returned arrays are not views of the file
    with pytest.raises(LogError, match="missing required channel 'tau_cmd'"):
        read_log(path, required=["tau_cmd"])
    assert snapshot(tmp_path) == before


def test_reader_never_modifies_truncated_input(tmp_path):
    good = write_log(full_log(), tmp_path / "good.parquet")
    cut = tmp_path / "cut.parquet"
    cut.write_bytes(good.read_bytes()[:-10])
    before = snapshot(tmp_path)
    with pytest.raises(LogError):
        read_log(cut)
    assert snapshot(tmp_path) == before


# ------------------------------------------------------------------------------------------ MCAP
JOINT_STATE = """std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""
IMU = """std_msgs/Header header
geometry_msgs/Quaternion orientation
geometry_msgs/Vector3 angular_velocity
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
"""
FEET = """bool left
bool right
"""
T0 = 1_700_000_000_000_000_000  # ns
NAMES12 = [f"arm_{i}" for i in range(2)] + list(BIPED_JOINT_NAMES)[::-1]  # file order: 2 arm joints, then reversed
QD_RAD = 4.0  # rad/s, written to the file in deg/s


def q_true(t: float) -> np.ndarray:
    """Joint positions (rad) at time t (s since T0) in our joint order."""
    return 0.1 * np.arange(D) - 0.4 + 0.5 * t


def _stamp(ns: int) -> dict:
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def write_mcap(path: Path, *, meta: dict | None = None, n_imu: int = 41, n_joint: int = 100) -> None:
    """Joint states at 100 Hz (t = 0 .. 0.99 s, log_time = stamp + 0/1/2 ms jitter), IMU at 50 Hz from
    0.105 s, foot contacts at 20 Hz from 0.1 s (alternating)."""
    from mcap_ros2.writer import Writer

    with open(path, "wb") as f:
        w = Writer(f)
        js = w.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE)
        imu = w.register_msgdef("sensor_msgs/msg/Imu", IMU)
        feet = w.register_msgdef("test_msgs/msg/Feet", FEET)
        for k in range(n_joint):
            ns = T0 + k * 10_000_000
            t = k * 0.01
            ours = q_true(t)
            pos = [9.0, 9.0] + [float(ours[BIPED_JOINT_NAMES.index(n)]) for n in NAMES12[2:]]
            vel = [0.0, 0.0] + [math.degrees(QD_RAD)] * D
            w.write_message("/joint_states", js, {"header": {"stamp": _stamp(ns), "frame_id": ""}, "name": NAMES12,
                                                  "position": pos, "velocity": vel, "effort": []},
                            log_time=ns + (k % 3) * 1_000_000)
        for k in range(n_imu):
            ns = T0 + 105_000_000 + k * 20_000_000
            t = 0.105 + k * 0.02
            half = 0.1 * t  # rotation 0.2 t rad about z
            w.write_message("/imu", imu, {"header": {"stamp": _stamp(ns), "frame_id": "base"},
                                          "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(half), "w": math.cos(half)},
                                          "angular_velocity": {"x": 0.0, "y": 0.0, "z": 1.0 + 2.0 * t}},
                            log_time=ns)
        for k in range(18):
            ns = T0 + 100_000_000 + k * 50_000_000
            w.write_message("/feet", feet, {"left": k % 2 == 0, "right": True}, log_time=ns)
        if meta is not None:
            w.add_metadata("legged_tendon_meta", {"json": json.dumps(meta)})
        w.finish()


TOPIC_MAP = {
    "time": {"topic": "/joint_states", "stamp": "header.stamp"},
    "q": {"topic": "/joint_states", "field": "position", "index": [NAMES12.index(n) for n in BIPED_JOINT_NAMES],
          "stamp": "header.stamp"},
    "qd": {"topic": "/joint_states", "field": "velocity", "index": list(range(2, 12)), "scale": math.pi / 180,
           "stamp": "header.stamp"},
    "base_quat": {"topic": "/imu", "field": ["orientation.x", "orientation.y", "orientation.z", "orientation.w"],
                  "stamp": "header.stamp"},
    "base_ang_vel": {"topic": "/imu", "field": ["angular_velocity.x", "angular_velocity.y", "angular_velocity.z"],
                     "stamp": "header.stamp"},
    "contact": {"topic": "/feet", "field": ["left", "right"]},
}


@pytest.fixture
def mcap_file(tmp_path) -> Path:
    path = tmp_path / "hw.mcap"
    write_mcap(path, meta=make_meta("tendon_biped", 100.0, source="hardware"))
    return path


def test_mcap_topic_map_alignment(mcap_file):
    log = read_log(mcap_file, topic_map=TOPIC_MAP, required=["q", "qd", "base_quat", "contact"])
    # IMU spans 0.105 .. 0.905 s, feet 0.1 .. 0.95 s: the 100 Hz base keeps 0.11 .. 0.90 s (80 samples)
    assert log.num_samples == 80
    t_abs = 0.11 + np.arange(80) * 0.01
    np.testing.assert_allclose(log.time, np.arange(80) * 0.01, rtol=0, atol=1e-12)
    np.testing.assert_allclose(log.channels["q"], np.stack([q_true(t) for t in t_abs]), rtol=0, atol=1e-12)
    np.testing.assert_allclose(log.channels["qd"], QD_RAD, rtol=1e-15)
    np.testing.assert_allclose(log.channels["base_ang_vel"][:, 2], 1.0 + 2.0 * t_abs, rtol=0, atol=1e-12)
    expected_quat = np.stack([[0.0, 0.0, math.sin(0.1 * t), math.cos(0.1 * t)] for t in t_abs])
    np.testing.assert_allclose(log.channels["base_quat"], expected_quat, rtol=0, atol=1e-5)
    # zero-order hold: the latest /feet message at or before t (messages at 0.1 + 0.05 k, left = k even)
    k_feet = np.floor((t_abs - 0.1) / 0.05 + 1e-9).astype(int)
    np.testing.assert_array_equal(log.channels["contact"][:, 0], (k_feet % 2 == 0).astype(float))
    np.testing.assert_array_equal(log.channels["contact"][:, 1], 1.0)
    assert log.meta["robot"] == "tendon_biped" and log.meta["source"] == "hardware"
    assert log.meta["mcap"] == {"time_base_topic": "/joint_states", "time_origin_ns": T0 + 110_000_000,
                                "dropped_base_samples": 20}


def test_mcap_log_time_stamps_and_rate_from_data(tmp_path):
    path = tmp_path / "lt.mcap"
    write_mcap(path)
    side = make_meta("tendon_biped", 1.0)
    del side["rate_hz"]
    Path(str(path) + ".meta.json").write_text(json.dumps(side))
    log = read_log(path, topic_map={"q": {"topic": "/joint_states", "field": "position", "index": list(range(2, 12))}},
                   validate=False)
    jitter = (np.arange(100) % 3) * 1e-3  # log_time = stamp + 0/1/2 ms
    np.testing.assert_allclose(log.time, np.arange(100) * 0.01 + jitter - jitter[0], rtol=0, atol=1e-12)
    # steps are 11, 11, 8, 11, 11, 8, ... ms: rate_hz is filled from the median step (11 ms)
    assert log.meta["rate_hz"] == pytest.approx(1.0 / 0.011, rel=1e-9)


def test_mcap_meta_argument_and_missing_meta(tmp_path):
    from legged_tendon.measurements.io_mcap import read_mcap

    path = tmp_path / "nometa.mcap"
    write_mcap(path)
    tm = {"qd": TOPIC_MAP["qd"]}
    with pytest.raises(LogError, match="no metadata"):
        read_log(path, topic_map=tm)
    log = read_mcap(path, tm, meta=make_meta("tendon_biped", 100.0))
    assert log.channels["qd"].shape == (100, 10)


def test_mcap_degrees_caught_without_scale(mcap_file):
    tm = dict(TOPIC_MAP)
    tm["qd"] = {k: v for k, v in TOPIC_MAP["qd"].items() if k != "scale"}
    with pytest.raises(LogError, match="'qd' sample 0 .*degrees/s given instead of rad/s"):
        read_log(mcap_file, topic_map=tm)


def test_mcap_json_messages(tmp_path):
    from mcap.writer import Writer

    path = tmp_path / "json.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("Pose", "jsonschema", b"{}")
        cid = w.register_channel("/pose", "json", sid)
        for k in range(5):
            msg = {"pos": [0.1 * k, 0.0, 0.8], "t": 0.02 * k}
            w.add_message(cid, log_time=T0 + k, publish_time=T0 + k, data=json.dumps(msg).encode())
        w.add_metadata("legged_tendon_meta", {"json": json.dumps(make_meta("r", 50.0))})
        w.finish()
    log = read_log(path, topic_map={"base_pos": {"topic": "/pose", "field": "pos", "stamp": "t"}})
    np.testing.assert_allclose(log.time, np.arange(5) * 0.02, atol=1e-12)
    np.testing.assert_allclose(log.channels["base_pos"][:, 0], np.arange(5) * 0.1, atol=1e-15)


@pytest.mark.parametrize("entry,frag", [
    ({"q": {"topic": "/nope", "field": "position"}}, "topic '/nope' not in the file"),
    ({"q": {"topic": "/joint_states", "field": "pos"}}, "message 0 (q): message has no field 'pos'"),
    ({"q": {"topic": "/joint_states", "field": "position", "index": [0, 12]}}, "index [0, 12] out of range"),
    ({"q": {"topic": "/joint_states", "field": "position", "gain": 2}}, "unknown key(s) gain"),
    ({"q": {"topic": "/joint_states"}}, "'field' must be a dotted path"),
    ({"q": {"topic": "/joint_states", "field": "position", "interp": "cubic"}}, "'interp' must be"),
    ({"q": {"topic": "/joint_states", "field": "position", "scale": [1.0, 2.0]}}, "'scale' has 2 entries"),
    ({"joint_pos": {"topic": "/joint_states", "field": "position"}}, "unknown channel"),
    ({"q": {"topic": "/joint_states", "field": "position"}, "qd": {"topic": "/joint_states", "field": "velocity",
                                                                   "stamp": "header.stamp"}}, "two stamp sources"),
    ({"q": {"topic": "/joint_states", "field": "header.frame_id"}}, "not a number"),
    ({"q": {"topic": "/joint_states", "field": "position", "stamp": "header.frame_id"}}, "neither {sec, nanosec}"),
    ({"time": {"topic": "/joint_states", "field": "x"}}, "time entry takes only 'topic' and 'stamp'"),
    ({}, "topic_map must be a non-empty dict"),
])
def test_mcap_topic_map_errors(mcap_file, entry, frag):
    with pytest.raises(LogError) as info:
        read_log(mcap_file, topic_map=entry)
    assert frag in str(info.value) and str(mcap_file) in str(info.value)


def test_mcap_too_few_samples_and_no_overlap(tmp_path):
    path = tmp_path / "one_imu.mcap"
    write_mcap(path, meta=make_meta("tendon_biped", 100.0), n_imu=1)
    with pytest.raises(LogError, match="topic '/imu': 1 message.*need at least 2"):
        read_log(path, topic_map={"q": TOPIC_MAP["q"], "base_quat": TOPIC_MAP["base_quat"]})
    path2 = tmp_path / "early.mcap"
    write_mcap(path2, meta=make_meta("tendon_biped", 100.0), n_joint=5)  # joints end at 0.04 s, IMU starts 0.105
    with pytest.raises(LogError, match="does not overlap the span of '/imu'"):
        read_log(path2, topic_map={"q": TOPIC_MAP["q"], "base_quat": TOPIC_MAP["base_quat"]})


def test_mcap_needs_topic_map_and_rejects_truncation(mcap_file, tmp_path):
    with pytest.raises(LogError, match="needs a topic_map"):
        read_log(mcap_file)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(mcap_file.read_bytes()[: mcap_file.stat().st_size // 2])
    with pytest.raises(LogError, match="cannot read MCAP \\(truncated or corrupt\\?\\)"):
        read_log(cut, topic_map=TOPIC_MAP)


def test_mcap_reader_never_modifies_input(mcap_file):
    os.utime(mcap_file, ns=(1_000_000_000, 1_000_000_000))
    before = snapshot(mcap_file.parent)
    read_log(mcap_file, topic_map=TOPIC_MAP)
    with pytest.raises(LogError):
        read_log(mcap_file, topic_map=TOPIC_MAP, required=["tau_cmd"])
    assert snapshot(mcap_file.parent) == before
