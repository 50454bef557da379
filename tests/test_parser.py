"""One flag style: every long flag in either spelling (- or _), one-line errors, subcommands included."""

from __future__ import annotations

import pytest

from legged_tendon.utils.parser import OneLineParser


def _parser() -> OneLineParser:
    ap = OneLineParser(prog="tool")
    ap.add_argument("--num_envs", type=int)
    ap.add_argument("--sensor-delay", type=float)
    ap.add_argument("rest", nargs="*")
    return ap


def test_either_spelling_reaches_the_same_flag():
    ap = _parser()
    for argv in (["--num_envs", "8", "--sensor-delay", "0.5"], ["--num-envs", "8", "--sensor_delay", "0.5"],
                 ["--num-envs=8", "--sensor_delay=0.5"]):
        a = ap.parse_args(argv)
        assert (a.num_envs, a.sensor_delay) == (8, 0.5), argv


def test_arguments_after_double_dash_are_left_alone():
    a = _parser().parse_args(["--num-envs", "2", "--", "--num-envs"])
    assert a.num_envs == 2 and a.rest == ["--num-envs"]


def test_unknown_flag_is_one_line_exit_2(capsys):
    with pytest.raises(SystemExit) as e:
        _parser().parse_args(["--num-env", "2"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("tool: error:") and "--num-env" in err


def test_workbench_subcommands_take_both_spellings():
    from legged_tendon.sysid.cli import build_parser

    ap = build_parser()
    a = ap.parse_args(["compare", "--log", "x.csv", "--sensor_delay", "0.002", "--per_joint"])
    b = ap.parse_args(["compare", "--log", "x.csv", "--sensor-delay", "0.002", "--per-joint"])
    assert (a.sensor_delay, a.per_joint) == (b.sensor_delay, b.per_joint) == (0.002, True)


def test_train_flags_take_both_spellings():
    from legged_tendon.utils.cli import base_parser

    a = base_parser("train").parse_args(["--num-envs", "4", "--max-iterations", "3", "--load-run", "r1"])
    assert (a.num_envs, a.max_iterations, a.load_run) == (4, 3, "r1")
