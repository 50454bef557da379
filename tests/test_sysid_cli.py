"""The workbench command line: every subcommand on a small generated log, progress on stderr, the
HTML report, and one-line errors for bad arguments and files."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from legged_tendon import REPO_ROOT
from legged_tendon.assets.actuator_params import load_actuator_params
from legged_tendon.measurements import read_log
from legged_tendon.sysid.cli import main

SCRIPT = REPO_ROOT / "legged_tendon" / "scripts" / "workbench.py"


@pytest.fixture(scope="module")
def log_path(tmp_path_factory):
    p = tmp_path_factory.mktemp("wb") / "log.npz"
    rc = main(["generate", "--effect", "delay", "--joint", "right_ankle_pitch", "--effect-params", "d=0.01",
               "--duration", "5", "--seed", "2", "--out", str(p)])
    assert rc == 0
    return p


def _run(argv, capsys):
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def test_generate(log_path):
    log = read_log(log_path)
    assert log.meta["hidden_effect"]["params"] == {"d": 0.01}
    assert log.num_samples == 2500


def test_compare_diagnose_refit(log_path, tmp_path, capsys):
    rc, out, _ = _run(["compare", "--log", str(log_path), "--per-joint", "--json", str(tmp_path / "c.json")], capsys)
    assert rc == 0 and "right_ankle_pitch" in out and (tmp_path / "c.json").exists()
    rc, out, err = _run(["diagnose", "--log", str(log_path), "--top", "3"], capsys)
    assert rc == 0
    first = next(line for line in out.splitlines() if line.strip().startswith("1"))
    assert "delay@right_ankle_pitch" in first
    assert "screened" in err  # progress on stderr
    rc, out, _ = _run(["refit", "--log", str(log_path), "--effect", "delay", "--joint", "right_ankle_pitch",
                       "--export", str(tmp_path / "fit.toml")], capsys)
    assert rc == 0 and "delay@right_ankle_pitch.d" in out and "95% CI" in out
    loaded = load_actuator_params(tmp_path / "fit.toml")
    assert loaded.effects[0]["name"] == "delay"
    assert abs(loaded.effects[0]["params"]["d"] - 0.01) < 5e-4
    rc, out, _ = _run(["compare", "--log", str(log_path), "--params", str(tmp_path / "fit.toml")], capsys)
    assert rc == 0


def test_report(log_path, tmp_path, capsys):
    out_dir = tmp_path / "report"
    rc, out, err = _run(["report", "--log", str(log_path), "--robot", "tendon_biped", "--out", str(out_dir),
                         "--max-effects", "2"], capsys)
    assert rc == 0, err
    assert "added: + delay@right_ankle_pitch" in out
    html = (out_dir / "index.html").read_text()
    for section in ("1. Compare", "Diagnose (round 1)", "Add and refit: + delay@right_ankle_pitch", "3. Model ladder",
                    "4. Export", "the hidden effect of this generated log"):
        assert section in html
    pngs = sorted(p.name for p in out_dir.glob("*.png"))
    assert {"compare_nominal.png", "compare_final.png", "waterfall.png", "ranking_1.png"} <= set(pngs)
    for name in pngs:
        assert f"src='{name}'" in html
        assert (out_dir / name).stat().st_size < 150_000
    assert (out_dir / "actuators_fitted.toml").exists() and (out_dir / "dr_ranges.toml").exists()
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) >= 5 and all(ln.startswith("[") for ln in lines)
    rc, _, err = _run(["report", "--log", str(log_path), "--out", str(out_dir)], capsys)
    assert rc == 2 and "not empty" in err


@pytest.mark.parametrize("argv, msg", [
    (["compare", "--log", "/nonexistent/log.npz"], "file not found"),
    (["compare", "--log", "log.txt"], "cannot read .txt"),
    (["compare", "--log", "{log}", "--robot", "no_robot"], "unknown robot 'no_robot'"),
    (["compare", "--log", "{log}", "--params", "/nonexistent.toml"], "file not found"),
    (["diagnose", "--log", "{log}", "--alpha", "2"], "--alpha must be in (0, 1)"),
    (["refit", "--log", "{log}", "--effect", "nope", "--joint", "left_knee_pitch"], "unknown effect 'nope'"),
    (["refit", "--log", "{log}", "--effect", "tendon_slack", "--joint", "left_hip_roll"], "does not apply"),
    (["refit", "--log", "{log}", "--effect", "delay", "--joint", "left_elbow"], "unknown joint 'left_elbow'"),
    (["generate", "--effect", "delay", "--joint", "a", "--joint", "b", "--out", "x.npz"], "one per --effect"),
    (["generate", "--effect", "delay", "--effect-params", "d=9", "--out", "{tmp}/x.npz"], "outside its physical bounds"),
    (["report", "--log", "{log}", "--out", "{tmp}/r", "--max-effects", "0"], "--max-effects must be >= 1"),
    (["compare", "--log", "{log}", "--start", "5"], "--start 5 s is at or past the log's end (4.998 s"),
    (["compare", "--log", "{log}", "--start", "2", "--end", "1"], "--end 1 s must be after --start 2 s"),
    (["diagnose", "--log", "{log}", "--end", "-1"], "--end -1.0: expected seconds >= 0"),
])
def test_one_line_errors(argv, msg, log_path, tmp_path, capsys):
    argv = [a.replace("{log}", str(log_path)).replace("{tmp}", str(tmp_path)) for a in argv]
    rc, _, err = _run(argv, capsys)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("workbench.py: error: ") and msg in lines[0], err


@pytest.mark.parametrize("argv, msg", [
    (["compare", "--log", "{log}", "--json", "{tmp}"], "--json: {tmp} is a folder"),
    (["compare", "--log", "{log}", "--json", "{tmp}/missing/c.json"], "folder {tmp}/missing does not exist"),
    (["refit", "--log", "{log}", "--effect", "delay", "--joint", "left_knee_pitch", "--export", "{tmp}/no/fit.toml"],
     "--export: {tmp}/no/fit.toml: folder {tmp}/no does not exist"),
    (["export", "--log", "{log}", "--out", "{tmp}"], "--out: {tmp} is a folder"),
    (["generate", "--out", "{tmp}/missing/x.npz"], "--out: {tmp}/missing/x.npz: folder"),
    (["compare", "--log", "{log}", "--params", "{tmp}"], "{tmp}: Is a directory"),  # an OSError, one line too
    (["diagnose", "--log", "{log}", "--top", "0"], "--top must be >= 1, got 0"),
    (["coverage", "--effect", "delay", "--seeds", "0"], "--seeds must be >= 1, got 0"),
])
def test_bad_paths_are_one_line_errors_before_any_work(argv, msg, log_path, tmp_path, capsys):
    sub = lambda a: a.replace("{log}", str(log_path)).replace("{tmp}", str(tmp_path))
    rc, out, err = _run([sub(a) for a in argv], capsys)
    assert rc == 2 and not out  # nothing was computed
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("workbench.py: error: ") and sub(msg) in lines[0], err


@pytest.mark.parametrize("argv, msg", [
    (["compare"], "the following arguments are required: --log"),
    (["bogus"], "invalid choice: 'bogus'"),
    (["generate", "--out", "x.npz", "--duration", "nan"], "--duration: expected a finite value > 0, got 'nan'"),
    (["generate", "--out", "x.npz", "--effect", "delay", "--effect-params", "d=inf"], "d: expected a finite number"),
    (["diagnose", "--log", "x.npz", "--top", "many"], "--top: invalid int value: 'many'"),
])
def test_usage_errors_are_one_line(argv, msg, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "error: " in lines[0] and msg in lines[0], lines  # no usage block


def test_malformed_file_is_rejected(tmp_path, log_path, capsys):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"\x00" * 100)
    rc, _, err = _run(["compare", "--log", str(bad)], capsys)
    assert rc == 2 and str(bad) in err and len(err.strip().splitlines()) == 1
    log = read_log(log_path)
    chans = {k: v for k, v in log.channels.items() if k != "tau_cmd"}
    np.savez(tmp_path / "nocmd.npz", __meta__=np.array(__import__("json").dumps(log.meta)), **chans)
    rc, _, err = _run(["compare", "--log", str(tmp_path / "nocmd.npz")], capsys)
    assert rc == 2 and "tau_cmd" in err


def test_a_log_without_excitation_is_one_line(tmp_path, log_path, capsys):
    from legged_tendon.measurements import write_log

    log = read_log(log_path)
    still = log.with_channels({k: np.repeat(v[:1], log.num_samples, axis=0) for k, v in log.channels.items()
                               if k != "time"})
    path = write_log(still, tmp_path / "still.npz")
    rc, _, err = _run(["identify", "--log", str(path)], capsys)
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("warning")]
    assert rc == 2 and len(lines) == 1 and "nothing to identify" in lines[0] and "Traceback" not in err


def test_a_gap_in_time_is_a_warning(tmp_path, log_path, capsys):
    from legged_tendon.measurements import write_log

    log = read_log(log_path)
    t = log.time.copy()
    t[1200:] += 0.5
    path = write_log(log.with_channels({"time": t}), tmp_path / "gap.npz")
    rc, out, err = _run(["compare", "--log", str(path)], capsys)
    assert rc == 0 and "fit%" in out
    assert "warning: " in err and "1 gap(s) in time (longest 0.502 s" in err and "left out of the fit" in err


def test_a_window_of_the_log_is_what_is_compared(tmp_path, log_path, capsys):
    from legged_tendon.measurements import write_log

    log = read_log(log_path)
    t0 = 1.7e9  # an epoch time base: the window is in seconds after the first sample
    path = write_log(log.with_channels({"time": log.time + t0}), tmp_path / "epoch.npz")
    part = write_log(log.slice(1.0, 4.0), tmp_path / "part.npz")
    rc, windowed, _ = _run(["compare", "--log", str(path), "--start", "1", "--end", "4", "--json",
                            str(tmp_path / "w.json")], capsys)
    assert rc == 0
    rc, cut, _ = _run(["compare", "--log", str(part), "--json", str(tmp_path / "p.json")], capsys)
    assert rc == 0 and windowed == cut  # the same 3 s, whether cut by the option or in the file
    rc, whole, _ = _run(["compare", "--log", str(log_path)], capsys)
    assert whole != windowed


def test_usage_errors_exit_2(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["compare"])
    assert exc.value.code == 2
    assert "--log" in capsys.readouterr().err


def test_script_entry_point():
    r = subprocess.run([sys.executable, str(SCRIPT), "--help"], capture_output=True, text=True, timeout=120, check=False)
    assert r.returncode == 0 and "report" in r.stdout
