"""A robot's own CSV (its column names, units, extra columns, no sidecar) read through a column map."""

from __future__ import annotations

import numpy as np
import pytest
import tomli_w
from conftest import ROBOT_TOML

from legged_tendon.assets.robot_params import load_robot_params
from legged_tendon.measurements import LogError
from legged_tendon.measurements.column_map import load_column_map, read_mapped_csv
from legged_tendon.sysid.cli import main
from legged_tendon.sysid.excitation import ExcitationConfig
from legged_tendon.sysid.generate import GeneratorConfig, generate

CHANNELS = ("q", "qd", "m_pos", "tau_cmd", "tau_m", "tau_j")
MAP = """
robot = "tendon_biped"
joint_names = {names}
rate_hz = 500
time = {{ column = "stamp_ms", scale = 0.001 }}

[channels]
q = "/js/{{joint}}/position"
qd = {{ columns = "/js/{{joint}}/velocity" }}
m_pos = {{ columns = "enc_{{joint}}", scale = {lsb} }}
tau_cmd = "cmd_{{joint}}"
tau_m = {{ columns = "cur_{{joint}}", scale = 0.001 }}
tau_j = {{ columns = {tau_cols}, scale = 0.001 }}
"""


@pytest.fixture(scope="module")
def log(params):
    cfg = GeneratorConfig(excitation=ExcitationConfig(duration=2.0, rate_hz=500.0), seed=6)
    return generate(params, load_robot_params(ROBOT_TOML), [], cfg)


def _foreign(log, tmp_path):
    """The log as a lab logger might write it: ms, mN*m, encoder steps of 1e-4 rad, own names, extra columns,
    columns in its own order; the expected values are the log's by construction."""
    J = log.joint_names
    lsb = 1e-4
    cols = {"seq": np.arange(log.num_samples, dtype=float), "stamp_ms": 1000.0 * log.time,
            "battery_V": np.full(log.num_samples, 48.2)}
    for k, j in enumerate(J):
        cols[f"/js/{j}/position"] = log["q"][:, k]
        cols[f"/js/{j}/velocity"] = log["qd"][:, k]
        cols[f"enc_{j}"] = log["m_pos"][:, k] / lsb
        cols[f"cmd_{j}"] = log["tau_cmd"][:, k]
        cols[f"cur_{j}"] = 1000.0 * log["tau_m"][:, k]
        cols[f"tq{k}"] = 1000.0 * log["tau_j"][:, k]
    names = sorted(cols)  # the logger's order, not the schema's
    csv = tmp_path / "lab.csv"
    data = np.stack([cols[n] for n in names], axis=1)
    csv.write_text(",".join(names) + "\n" + "\n".join(",".join(repr(float(v)) for v in row) for row in data) + "\n")
    cmap = tmp_path / "lab_map.toml"
    meta = tomli_w.dumps({"meta": {k: log.meta[k] for k in ("conventions", "sensor_pipeline")}})
    cmap.write_text(MAP.format(names=str(list(J)).replace("'", '"'), lsb=lsb,
                               tau_cols=str([f"tq{k}" for k in range(len(J))]).replace("'", '"')) + meta)
    return csv, cmap


def test_the_mapped_csv_reads_back_the_log(log, tmp_path):
    csv, cmap = _foreign(log, tmp_path)
    out = read_mapped_csv(csv, cmap)
    assert out.joint_names == log.joint_names and out.meta["robot"] == "tendon_biped" and out.rate_hz == 500.0
    assert np.allclose(out.time, log.time, atol=1e-12)
    for c in CHANNELS:
        assert np.allclose(out[c], log[c], rtol=1e-12, atol=1e-12), c
    assert set(out.channels) == {"time", *CHANNELS}  # seq, battery_V: not in the map, not read


def test_the_workbench_compares_it_as_the_original(log, tmp_path, capsys):
    csv, cmap = _foreign(log, tmp_path)
    from legged_tendon.measurements import write_log

    ref = write_log(log, tmp_path / "ref.npz")
    assert main(["compare", "--log", str(ref)]) == 0
    want = capsys.readouterr().out
    assert main(["compare", "--log", str(csv), "--column-map", str(cmap)]) == 0
    got = capsys.readouterr().out
    table = [ln for ln in want.splitlines() if ln.startswith(("tau_m ", "tau_j "))]
    assert table and all(ln in got for ln in table)


@pytest.mark.parametrize("edit, msg", [
    (lambda s: s.replace('"cmd_{joint}"', '"command_{joint}"'), "no column 'command_left_hip_pitch' (tau_cmd column 0"),
    (lambda s: s.replace("[channels]", "[channels]\nfoo = 1"), None),  # not a schema channel
    (lambda s: s.replace("rate_hz = 500", "rate = 500"), "unknown key(s) ['rate']"),
    (lambda s: s.replace('tau_cmd = "cmd_{joint}"', 'tau_cmd = ["cmd_a"]'), "channels.tau_cmd: 1 column"),
    (lambda s: s.replace('tau_cmd = "cmd_{joint}"', 'tau_cmdd = "cmd_{joint}"'), "did you mean 'tau_cmd'"),
    (lambda s: s.replace("[channels]", '[channels]\ncontact = "foot_{joint}"'), "pattern is for per-joint channels"),
    (lambda s: s.replace("scale = 0.001 }\ntau_j", 'scale = "milli" }\ntau_j'), "channels.tau_m.scale must be"),
])
def test_bad_maps_and_missing_columns_are_one_line_errors(log, tmp_path, edit, msg):
    csv, cmap = _foreign(log, tmp_path)
    cmap.write_text(edit(cmap.read_text()))
    with pytest.raises(LogError) as info:
        read_mapped_csv(csv, cmap)
    text = str(info.value)
    assert "\n" not in text and (msg is None or msg in text), text
    if msg is None:
        assert "channels.foo: not a schema channel" in text


def test_a_missing_column_names_the_closest(log, tmp_path):
    csv, cmap = _foreign(log, tmp_path)
    cmap.write_text(cmap.read_text().replace('"cur_{joint}"', '"curr_{joint}"'))
    with pytest.raises(LogError, match="closest: 'cur_left_hip_pitch'"):
        read_mapped_csv(csv, load_column_map(cmap))


def test_a_schema_csv_with_the_robots_own_extra_columns_is_read_without_them(log, tmp_path, capsys):
    """Columns that are neither schema channels nor x_ extras (a battery voltage, an IMU axis) are left
    out with one warning that names them; the comparison equals the log's without them."""
    from legged_tendon.measurements import write_log

    plain = write_log(log, tmp_path / "plain.csv")
    assert main(["compare", "--log", str(plain)]) == 0
    want = capsys.readouterr().out
    lines = plain.read_text().splitlines()
    extra = tmp_path / "extra.csv"
    extra.write_text("\n".join([lines[0] + ",battery_V,imu.ax"] + [ln + ",48.2,0.1" for ln in lines[1:]]) + "\n")
    (tmp_path / "extra.csv.meta.json").write_text((tmp_path / "plain.csv.meta.json").read_text())
    assert main(["compare", "--log", str(extra)]) == 0
    got = capsys.readouterr()
    assert "ignoring 2 column(s) that are not schema channels: battery_V, imu" in got.err
    table = [ln for ln in want.splitlines() if ln.startswith(("tau_m ", "tau_j "))]
    assert table and all(ln in got.out for ln in table)
    assert extra.read_text().splitlines()[0].endswith(",battery_V,imu.ax")  # the user's file is untouched
