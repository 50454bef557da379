"""What the workbench prints: readable cells for candidates without a quick fit (no ``-inf``), the alarm line naming
the test that triggered it, Python warnings as one ``warning: ...`` line, ``--end inf``, and the unit hint of an
implausible joint angle (degrees or encoder counts)."""

from __future__ import annotations

import math
import subprocess
import sys
import warnings
from html import escape
from pathlib import Path

import numpy as np
import pytest

from legged_tendon.actuator.effects import get_effect
from legged_tendon.measurements import LogError, read_log, validate_log, write_log
from legged_tendon.sysid import cli
from legged_tendon.sysid.cli import main
from legged_tendon.sysid.diagnose import Alarm, Candidate, Diagnosis, candidate_cells

JOINTS = ("left_hip_pitch", "left_knee_pitch", "right_knee_pitch")


@pytest.fixture(scope="module")
def log_path(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("out") / "log.npz"
    rc = main(["generate", "--effect", "delay", "--joint", "right_ankle_pitch", "--effect-params", "d=0.01",
               "--duration", "3", "--rate", "250", "--seed", "4", "--out", str(p)])
    assert rc == 0
    return p


def _run(argv: list[str], capsys) -> tuple[int, str, str]:
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


# ------------------------------------------------------------------------------------- candidate table
def _candidates() -> list[Candidate]:
    eff = get_effect("delay")
    fitted = Candidate(eff, 0, f"delay@{JOINTS[0]}", [("tau_m", 0)], stat=120.0, p_adjusted=1e-9, significant=True,
                       theta0=np.array([0.004]), theta=np.array([0.005]), gain=900.0, rss0=1000.0, reduction=0.9,
                       score=880.5)
    unfitted = Candidate(eff, 1, f"delay@{JOINTS[1]}", [("tau_m", 1)], stat=60.0, p_adjusted=1e-4, significant=True,
                         theta0=np.array([0.002]))  # significant beyond max_fits: no quick fit, score -inf
    ns = Candidate(eff, 2, f"delay@{JOINTS[2]}", [("tau_m", 2)], stat=0.0, p_adjusted=1.0, theta0=np.array([0.0]))
    return [fitted, unfitted, ns]


def _alarm(joint: str, lb_p: float, xcorr_p: float, flagged: bool, channel: str = "tau_j") -> Alarm:
    return Alarm(channel, joint, 12.1 if lb_p > 0.5 else 95.0, lb_p, -0.5, "sign(qd)", 0, xcorr_p, flagged)


def _diagnosis(alarms: list[Alarm] | None = None) -> Diagnosis:
    if alarms is None:
        alarms = [_alarm(j, 0.9, 0.8, False) for j in JOINTS]
    return Diagnosis(_candidates(), alarms, 0.01, 5000, 1000.0, JOINTS)


def test_candidates_without_a_quick_fit_print_words_not_minus_inf():
    fitted, unfitted, ns = _candidates()
    assert candidate_cells(fitted) == ("90.0 %", "880.5")
    assert candidate_cells(unfitted) == ("not fitted", "not fitted")
    assert candidate_cells(ns) == ("n.s.", "n.s.")
    text = _diagnosis().format_text()
    assert "inf" not in text and "-%" not in text
    rows = text.splitlines()
    assert rows[0].split()[4:6] == ["removed", "score"]
    assert "90.0 %" in rows[1] and "880.5" in rows[1]
    assert rows[3].split()[4:6] == ["n.s.", "n.s."]
    assert "n.s.: not significant (not fitted)" in rows[4]


def test_html_report_uses_the_same_cells(tmp_path):
    from legged_tendon.sysid.report import _diag_html

    html = _diag_html(_diagnosis(), 1, tmp_path, [])
    assert "<td>n.s.</td><td>n.s.</td>" in html and "<td>not fitted</td>" in html and "<td>90.0 %</td>" in html
    assert "inf" not in html.replace("information", "")
    assert "No alarm" in html


# ----------------------------------------------------------------------------------------- alarm line
def test_alarm_names_the_cross_correlation_that_triggered_it():
    """Ljung-Box p = 0.91 (white) but the cross-correlation p is tiny: the line says so, not "not white"."""
    alarms = [_alarm("left_hip_pitch", 0.91, 1e-10, True)] + [_alarm(j, 0.9, 0.8, False) for j in JOINTS[1:]]
    line = _diagnosis(alarms).format_text().splitlines()[-1]
    assert line.startswith("ALARM: 1 of 3 residual column(s) flagged (1 correlated with an input, 0 not white)")
    worst = line.split("worst ", 1)[1]
    assert worst.startswith("tau_j[left_hip_pitch]: cross-correlation with sign(qd) = -0.50 at lag 0, p = 1e-10")
    assert "Holm-adjusted over 3 columns: 6e-10 <= alpha = 0.01" in worst  # 1e-10 x 2 tests x 3 columns
    assert worst.endswith("other test: Ljung-Box Q = 12.1, p = 0.91")


def test_alarm_names_ljung_box_when_whiteness_triggered_it(tmp_path):
    from legged_tendon.sysid.report import _diag_html

    alarms = [_alarm("left_knee_pitch", 1e-8, 0.5, True, "enc_err")] + [_alarm(j, 0.9, 0.8, False) for j in JOINTS[::2]]
    diag = _diagnosis(alarms)
    line = diag.format_text().splitlines()[-1]
    assert "(0 correlated with an input, 1 not white)" in line
    assert "worst enc_err[left_knee_pitch]: Ljung-Box Q = 95.0, p = 1e-08 (x 2 tests" in line
    assert "other test: cross-correlation with sign(qd)" in line
    html = _diag_html(diag, 1, tmp_path, [])
    assert f"Alarm: {escape(diag.alarm_text())} - something is still missing." in html


def test_alarm_line_on_a_real_diagnosis_matches_its_flags(log_path, capsys):
    rc, out, _ = _run(["diagnose", "--log", str(log_path), "--top", "200"], capsys)
    assert rc == 0 and "inf" not in out and "n.s." in out
    (line,) = [ln for ln in out.splitlines() if ln.startswith(("ALARM", "no alarm"))]
    if line.startswith("ALARM"):
        assert "<= alpha = 0.01" in line and "other test: " in line


# ---------------------------------------------------------------------------------------------- warnings
def test_a_log_warning_is_one_clean_line(log_path, tmp_path, capsys):
    csv = write_log(read_log(log_path), tmp_path / "cut.csv")
    csv.write_text(csv.read_text().rstrip("\n"))  # no line end after the last row
    before = warnings.showwarning
    rc, out, err = _run(["compare", "--log", str(csv)], capsys)
    assert rc == 0 and "fit%" in out
    lines = [ln for ln in err.splitlines() if "truncated file?" in ln]
    assert len(lines) == 1 and lines[0].startswith(f"warning: {csv}: truncated file? last row"), err
    assert "LogWarning" not in err and ".py:" not in err and "read_log(" not in err
    assert warnings.showwarning is before  # the hook is the CLI's only, not left installed


def test_other_warnings_name_their_category(log_path, monkeypatch, capsys):
    def noisy(args) -> int:
        warnings.warn("plain user warning\n  on two lines", stacklevel=1)
        np.log(np.zeros(1))  # RuntimeWarning: divide by zero
        return 0

    monkeypatch.setattr(cli, "cmd_compare", noisy)
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        rc, _, err = _run(["compare", "--log", str(log_path)], capsys)
    assert rc == 0
    assert err.splitlines() == ["warning: plain user warning on two lines",
                                "warning: RuntimeWarning: divide by zero encountered in log"], err


def test_importing_the_cli_leaves_warnings_alone():
    code = ("import warnings; before = warnings.showwarning; import legged_tendon.sysid.cli; "
            "import legged_tendon.scripts.workbench; assert warnings.showwarning is before")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert r.returncode == 0, r.stderr


# -------------------------------------------------------------------------------------------------- --end
def test_end_inf_is_the_whole_log(log_path, capsys):
    rc, whole, _ = _run(["compare", "--log", str(log_path)], capsys)
    rc2, inf, err = _run(["compare", "--log", str(log_path), "--end", "inf"], capsys)
    assert rc == rc2 == 0 and inf == whole, err
    rc, part, _ = _run(["compare", "--log", str(log_path), "--start", "1", "--end", "inf"], capsys)
    rc2, part2, _ = _run(["compare", "--log", str(log_path), "--start", "1"], capsys)
    assert rc == rc2 == 0 and part == part2


@pytest.mark.parametrize("value", ["nan", "-1", "-inf"])
def test_end_nan_and_negative_stay_refused(value, log_path, capsys):
    rc, _, err = _run(["compare", "--log", str(log_path), f"--end={value}"], capsys)
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and "expected seconds >= 0" in lines[0], err


# --------------------------------------------------------------------------------------- unit hint of q
@pytest.fixture(scope="module")
def log(log_path):
    return read_log(log_path)


def _hint(log, q: np.ndarray) -> str:
    with pytest.raises(LogError) as exc:
        validate_log(log.with_channels({"q": q}), source="run.csv")
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith("run.csv: channel 'q' sample ")
    return msg[msg.rindex("(") + 1:-1]


def test_encoder_counts_are_named(log):
    counts = np.round(log["q"] * 4096 / (2 * math.pi))
    assert _hint(log, counts) == "encoder counts given instead of radians?"
    # beyond 2 x 360 but not whole numbers: counts (scaled) or degrees (scaled)
    assert _hint(log, 1000.0 * log["q"] + 1721.0) == "encoder counts or degrees given instead of radians?"


def test_small_integer_counts_are_named(log):
    counts = np.round(log["q"] * 1024 / (2 * math.pi))  # within the degree range, but whole numbers
    assert np.abs(counts).max() < 720
    assert _hint(log, counts) == "encoder counts given instead of radians?"


def test_degrees_keep_the_degree_hint(log):
    assert _hint(log, np.degrees(log["q"])) == "degrees given instead of radians?"
    assert _hint(log, np.full_like(log["q"], 45.0)) == "degrees given instead of radians?"  # constant: no resolution
    one = np.zeros_like(log["q"])
    one[3, 1] = 45.0
    assert _hint(log, one) == "degrees given instead of radians?"  # a crafted log: 0 and one whole-degree value


def test_velocity_in_counts_per_second(log):
    qd = np.round(log["qd"] * 1e5)
    with pytest.raises(LogError, match=r"\(encoder counts/s given instead of rad/s\?\)"):
        validate_log(log.with_channels({"qd": qd}), source="run.csv")
    with pytest.raises(LogError, match=r"\(encoder counts/s or degrees/s given instead of rad/s\?\)"):
        validate_log(log.with_channels({"qd": log["qd"] * 1e5 + 0.5}), source="run.csv")
    qd = log["qd"].copy()
    qd[5, 0] = 300.5
    with pytest.raises(LogError, match=r"\(degrees/s given instead of rad/s\?\)"):
        validate_log(log.with_channels({"qd": qd}), source="run.csv")
