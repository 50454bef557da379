"""Several runs of one robot joined into one log: time continues after a pause, joints by name, the
step between runs left out like a gap, and mismatched runs refused with one line."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROBOT_TOML

from legged_tendon.assets.robot_params import load_robot_params
from legged_tendon.measurements import Log, LogError, write_log
from legged_tendon.measurements.concat import PAUSE_S, concat_logs
from legged_tendon.sysid.cli import main
from legged_tendon.sysid.data import ReplayConfig, prepare
from legged_tendon.sysid.excitation import ExcitationConfig
from legged_tendon.sysid.generate import GeneratorConfig, generate

RATE = 500.0


@pytest.fixture(scope="module")
def runs(params):
    robot = load_robot_params(ROBOT_TOML)
    return [generate(params, robot, [], GeneratorConfig(excitation=ExcitationConfig(duration=d, rate_hz=RATE), seed=s))
            for d, s in ((2.0, 1), (1.5, 2))]


def _reversed(log: Log) -> Log:
    D = log.num_joints
    chans = {k: (v[:, ::-1] if v.ndim == 2 and v.shape[1] == D else v) for k, v in log.channels.items()}
    return Log(chans, {**log.meta, "joint_names": log.joint_names[::-1]})


def test_runs_follow_each_other_with_their_joints_by_name(runs):
    a, b = runs
    joined, note = concat_logs([a, _reversed(b)], ["a.csv", "b.csv"])
    assert note is None and joined.num_samples == a.num_samples + b.num_samples
    t = joined.time
    # by construction: b starts PAUSE_S after a's last sample and keeps its own steps
    assert t[a.num_samples] == pytest.approx(a.time[-1] - a.time[0] + PAUSE_S)
    assert np.allclose(np.diff(t[a.num_samples:]), np.diff(b.time))
    assert np.array_equal(joined["tau_m"][a.num_samples:], b["tau_m"])  # un-reversed into a's order
    assert joined.meta["source"] == "a.csv + b.csv" and [s["samples"] for s in joined.meta["segments"]] == [
        a.num_samples, b.num_samples]
    assert concat_logs([a], ["a.csv"])[0] is a


def test_channels_not_in_every_run_are_left_out_with_a_note(runs):
    a, b = runs
    b_no_tj = b.subset([c for c in b.channels if c != "tau_j"])
    joined, note = concat_logs([a, b_no_tj], ["a.csv", "b.csv"])
    assert "tau_j" not in joined.channels and note == "a.csv + b.csv: channel(s) tau_j not in every run, left out"


@pytest.mark.parametrize("change, msg", [
    (lambda lg: Log(lg.channels, {**lg.meta, "robot": "other"}), "b.csv: metadata 'robot' is 'other'"),
    (lambda lg: Log({**lg.channels, "time": lg.time * 2}, {**lg.meta, "rate_hz": RATE / 2}),
     "b.csv: rate_hz 250 Hz, a.csv has 500 Hz"),
    (lambda lg: Log(lg.channels, {**lg.meta, "joint_names": ["x"] + lg.joint_names[1:]}),
     r"b.csv: joints differ from a.csv's \(only here: \['x'\]"),
    (lambda lg: Log(lg.channels, {**lg.meta, "conventions": {**lg.meta.get("conventions", {}), "tendon_stretch": "none"}}),
     "b.csv: metadata 'conventions'"),
])
def test_mismatched_runs_are_one_line_errors(runs, change, msg):
    a, b = runs
    with pytest.raises(LogError, match=msg):
        concat_logs([a, change(b)], ["a.csv", "b.csv"])


def test_the_step_between_runs_is_left_out_like_a_gap(runs, params):
    a, b = runs
    joined, _ = concat_logs([a, b], ["a.csv", "b.csv"])
    cfg = ReplayConfig(sg_window_s=0.02, gap_settle_s=0.1)
    data, da, db = (prepare(lg, params, cfg) for lg in (joined, a, b))
    assert any("1 gap(s) in time" in w for w in data.warnings)
    n = a.num_samples
    # by hand: from half the 0.02 s velocity window (5 samples) before the junction to 0.1 s (50) after it
    cut = np.zeros(joined.num_samples, dtype=bool)
    cut[n - 5: n + 50] = True
    expect = np.concatenate([da.valid, db.valid]) & ~cut
    assert np.array_equal(data.valid, expect)


def test_the_cli_takes_several_logs(runs, tmp_path, capsys):
    paths = [write_log(lg, tmp_path / f"run{k}.npz") for k, lg in enumerate(runs)]
    rc = main(["compare", "--log", *map(str, paths)])
    out, err = capsys.readouterr()
    assert rc == 0 and "1 gap(s) in time" in err and "tau_m" in out
    rc = main(["compare", "--log", str(paths[0]), str(tmp_path / "missing.npz")])
    err = capsys.readouterr().err
    assert rc == 2 and "missing.npz" in err and len(err.strip().splitlines()) == 1
