"""Logger artefacts: dropouts (NaN/inf samples, empty CSV cells) and repeated samples, filled or left out and said once."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROBOT_TOML

from legged_tendon.assets.robot_params import load_robot_params
from legged_tendon.measurements import Log, LogError, read_log, validate_log, write_log
from legged_tendon.measurements.dropouts import describe_dropouts, fill_dropouts
from legged_tendon.sysid.data import ReplayConfig, prepare
from legged_tendon.sysid.excitation import ExcitationConfig
from legged_tendon.sysid.generate import GeneratorConfig, generate
from legged_tendon.sysid.report import read_replay_log

RATE = 500.0


def _tiny(q: np.ndarray) -> Log:
    t = np.arange(q.shape[0]) / 10.0
    return Log({"time": t, "q": q}, {"robot": "x", "rate_hz": 10.0, "joint_names": ["a", "b"]})


def test_non_finite_values_are_interpolated_in_time_per_column():
    q = np.array([[0.0, 5.0], [np.nan, 6.0], [np.nan, np.inf], [3.0, 8.0], [4.0, np.nan]])
    lg = _tiny(q)
    filled, rows = fill_dropouts(lg, max_share=0.6)
    assert rows.tolist() == [False, True, True, False, True]
    # by hand: column a 0 -> 3 over three steps; column b 6 -> 8 over two; the end held at its last finite value
    assert filled["q"].tolist() == [[0.0, 5.0], [1.0, 6.0], [2.0, 7.0], [3.0, 8.0], [4.0, 8.0]]
    assert np.isnan(lg["q"][1, 0]) and np.isinf(lg["q"][2, 1])  # the input is not modified
    assert describe_dropouts(lg, rows, "x.csv") == ("x.csv: 3 sample(s) with NaN/inf in 'q' (2 run(s), longest 0.2 s "
                                                    "at t = 0.1 s)")
    clean = _tiny(np.zeros((5, 2)))
    same, none = fill_dropouts(clean)
    assert same is clean and not none.any()


def test_a_column_without_any_reading_or_too_many_dropouts_is_an_error():
    q = np.zeros((10, 2))
    q[:, 1] = np.nan
    with pytest.raises(LogError, match=r"x.csv: channel 'q' \(b\) has no finite sample"):
        fill_dropouts(_tiny(q), "x.csv")
    q = np.zeros((10, 2))
    q[:3, 0] = np.nan  # 30 % of the rows
    with pytest.raises(LogError, match=r"3 of 10 samples \(30 %\) hold NaN/inf \(at most 20 %"):
        fill_dropouts(_tiny(q), "x.csv")
    assert fill_dropouts(_tiny(q), max_share=0.3)[1].sum() == 3


@pytest.fixture(scope="module")
def log(params):
    cfg = GeneratorConfig(excitation=ExcitationConfig(duration=4.0, rate_hz=RATE), seed=3)
    return generate(params, load_robot_params(ROBOT_TOML), [], cfg)


@pytest.mark.parametrize("velocity, before", [("offline", 5), ("logged", 0)])
def test_samples_around_a_dropout_are_left_out_and_the_rest_replays_as_before(log, params, velocity, before):
    i0, n = 1000, 4
    q = log["q"].copy()
    q[i0:i0 + n, 3] = np.nan
    cfg = ReplayConfig(velocity=velocity, sg_window_s=0.02, gap_settle_s=0.1)
    plain = prepare(log, params, cfg)
    data = prepare(log.with_channels({"q": q}), params, cfg)
    after = 50  # 0.1 s at 500 Hz after the last dropped sample
    cut = np.zeros(log.num_samples, dtype=bool)
    cut[i0 - before: i0 + n + after] = True
    assert np.array_equal(data.valid, plain.valid & ~cut)
    (w,) = [w for w in data.warnings if "NaN" in w]
    assert f"{n} sample(s) with NaN/inf in 'q'" in w and f"{cut.sum()} samples around them left out" in w
    assert np.isfinite(data.inputs.q).all()
    far = np.arange(log.num_samples) > i0 + n + after + 50  # the chain's inputs far from the dropout: unchanged
    assert np.allclose(data.inputs.q[far], plain.inputs.q[far])


def test_empty_csv_cells_read_as_dropouts_and_the_workbench_accepts_them(log, tmp_path):
    path = tmp_path / "drop.csv"
    write_log(log, path)
    lines = path.read_text().splitlines()
    cells = lines[101].split(",")
    cells[2] = ""  # sample 100, the second q column
    lines[101] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(LogError, match=r"channel 'q' sample 100 .* is nan"):
        read_log(path)  # a stored log with NaN is still invalid by the schema
    lg = read_replay_log(path)
    assert np.isnan(lg["q"][100, 1]) and np.isfinite(np.delete(lg["q"], 100, axis=0)).all()
    validate_log(fill_dropouts(lg)[0])


def test_an_empty_last_cell_still_reads_as_a_cut_file(log, tmp_path):
    path = tmp_path / "cut.csv"
    write_log(log, path)
    text = path.read_text().rstrip("\n")
    path.write_text(text[: text.rfind(",") + 1] + "\n")
    with pytest.raises(LogError, match="truncated file: last row .* ends in an empty value"):
        read_log(path, validate=False)


def test_a_sample_written_twice_is_left_out_once_and_said(log, params):
    from legged_tendon.measurements.repeats import drop_repeated_samples

    i = 700
    keep = np.r_[np.arange(i + 1), i, np.arange(i + 1, log.num_samples)]  # sample i twice
    twice = Log({k: v[keep] for k, v in log.channels.items()}, log.meta)
    out, n = drop_repeated_samples(twice)
    assert n == 1 and out.num_samples == log.num_samples
    assert all(np.array_equal(out[k], log[k]) for k in log.channels)
    data = prepare(twice, params)
    assert data.log.num_samples == log.num_samples
    assert any("1 repeated sample(s)" in w for w in data.warnings)
    assert np.array_equal(data.valid, prepare(log, params).valid)
    other = {k: v.copy() for k, v in twice.channels.items()}
    other["q"][i + 1, 0] += 1e-3  # same time, another value: which one is right is not for the workbench to say
    with pytest.raises(LogError, match=f"channel 'time' sample {i + 1}: duplicated time"):
        prepare(Log(other, log.meta), params)
    assert drop_repeated_samples(log)[0] is log
