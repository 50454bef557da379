"""Command-line arguments of train.py / play.py: one-line errors naming the flag (argparse exits with
status 2), the device default and the CPU default env count, ``--actuators`` (a missing file or an
unknown effect fails before any run folder exists). Nothing is built or trained here."""

from __future__ import annotations

import argparse

import pytest
import torch

from legged_tendon.rl.play import add_play_args
from legged_tendon.scripts import play as play_script
from legged_tendon.scripts import train as train_script
from legged_tendon.utils import cli


def parse(argv: list[str], play: bool = False) -> tuple[argparse.ArgumentParser, argparse.Namespace]:
    ap = cli.base_parser("test")
    if play:
        add_play_args(ap)
    return ap, ap.parse_args(argv)


def expect_exit(capsys, argv: list[str], *needles: str) -> str:
    ap, args = parse(argv)
    with pytest.raises(SystemExit) as exc:
        cli.check_args(ap, args)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    for n in needles:
        assert n in err, f"{n!r} not in {err!r}"
    return err


@pytest.fixture
def no_cuda(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)


def test_unknown_task(capsys):
    err = expect_exit(capsys, ["--task", "biped_walk", "--device", "cpu"], "--task", "biped_walk")
    assert "biped_jump_direct" in err  # lists the registered tasks


@pytest.mark.parametrize("flag, value", [("--num_envs", "0"), ("--num_envs", "-4"), ("--max_iterations", "0")])
def test_non_positive_counts(capsys, flag, value):
    expect_exit(capsys, [flag, value, "--device", "cpu"], flag, value)


@pytest.mark.parametrize("device", ["tpu", "gpu", "cud:0"])
def test_bad_device_string(capsys, device):
    expect_exit(capsys, ["--device", device], "--device", device)


def test_cuda_device_without_cuda(capsys, no_cuda):
    expect_exit(capsys, ["--device", "cuda:0"], "--device", "CUDA is not available")


def test_cpu_default_env_count(no_cuda):
    ap, args = parse([])
    with pytest.warns(UserWarning, match="no CUDA device"):
        out = cli.check_args(ap, args)
    assert out.device == "cpu"
    assert out.num_envs == 64  # CPU_DEFAULT_ENVS: small enough for a 2-core machine
    assert cli.CPU_DEFAULT_ENVS == 64


def test_explicit_env_count_kept_on_cpu(no_cuda):
    ap, args = parse(["--num_envs", "8"])
    with pytest.warns(UserWarning):
        out = cli.check_args(ap, args)
    assert (out.device, out.num_envs) == ("cpu", 8)


def test_explicit_cpu_device_gets_the_cpu_env_count():
    """--device cpu without --num_envs: the CPU default (not the config's GPU-sized 4096)."""
    ap, args = parse(["--device", "cpu", "--task", "biped_jump_static", "--max_iterations", "2"])
    out = cli.check_args(ap, args)
    assert cli.CPU_DEFAULT_ENVS == 64
    assert (out.device, out.num_envs, out.task, out.max_iterations) == ("cpu", 64, "biped_jump_static", 2)
    ap, args = parse(["--device", "cpu", "--num_envs", "3"])
    assert cli.check_args(ap, args).num_envs == 3


def test_defaults():
    _, args = parse([], play=True)
    assert args.task == "biped_jump"
    assert args.seconds == 10.0 and args.log_format == "npz" and args.log_envs == 1
    assert args.load_run is None and args.checkpoint is None and not args.resume


def test_train_script_rejects_bad_args(capsys):
    with pytest.raises(SystemExit) as exc:
        train_script.main(["--num_envs", "0", "--device", "cpu"])
    assert exc.value.code == 2 and "--num_envs" in capsys.readouterr().err


@pytest.mark.parametrize("value", ["0", "-5"])
def test_train_script_rejects_non_positive_time_budget(capsys, tmp_path, value):
    with pytest.raises(SystemExit) as exc:
        train_script.main(["--max_time_s", value, "--device", "cpu", "--log_root", str(tmp_path)])
    assert exc.value.code == 2 and "--max_time_s must be > 0" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_play_script_rejects_non_positive_seconds(capsys):
    with pytest.raises(SystemExit) as exc:
        play_script.main(["--seconds", "0", "--device", "cpu"])
    assert exc.value.code == 2 and "--seconds" in capsys.readouterr().err


def test_play_script_missing_run_is_one_line_error(capsys, tmp_path):
    code = play_script.main(["--device", "cpu", "--load_run", str(tmp_path / "nope")])
    err = capsys.readouterr().err
    assert code == 2
    assert "--load_run" in err and len(err.strip().splitlines()) == 1


# ---------------------------------------------------------------------------------------- --set overrides
def test_set_parses_literals_and_strings():
    env, train = cli.parse_overrides(["env.sim.use_cuda_graph=False", "env.rewards.scales.alive=2.5",
                                      "train.runner.run_name=abc", "env.env.num_envs = 8"])
    assert env == {"sim.use_cuda_graph": False, "rewards.scales.alive": 2.5, "env.num_envs": 8}
    assert train == {"runner.run_name": "abc"}


def test_set_reaches_the_resolved_configs():
    ap, args = parse(["--device", "cpu", "--set", "env.sim.use_cuda_graph=False", "--set", "train.seed=7",
                      "--set", "env.sim.physics_dt=0.004"])
    args = cli.check_args(ap, args)
    assert args.env_overrides == {"sim.use_cuda_graph": False, "sim.physics_dt": 0.004}
    assert args.train_overrides == {"seed": 7}


@pytest.mark.parametrize("item, needle", [("sim.physics_dt=0.1", "env.<key>"), ("env.sim.physics_dt", "env.<key>"),
                                          ("model.sim.physics_dt=1", "env.<key>"),
                                          ("env.sim.no_such_key=1", "no_such_key"),
                                          ("env.sim.dt=0.004", "'sim.dt'"),  # renamed sim.physics_dt
                                          ("env.nosection.x=1", "nosection"),
                                          ("train.runner.bogus=1", "bogus")])
def test_set_bad_items_are_one_line_errors(capsys, item, needle):
    err = expect_exit(capsys, ["--device", "cpu", "--set", item], "--set", needle)
    errors = [ln for ln in err.splitlines() if "error:" in ln]
    assert len(errors) == 1 and "--set" in errors[0] and needle in errors[0]  # one line names the problem


# ---------------------------------------------------------------------------------------- --actuators
PLANT_FILE = "plant_hidden_effects.toml"  # resources/robots/tendon_biped/, found through the robot folder


def test_actuators_sets_the_actuator_file():
    ap, args = parse(["--device", "cpu", "--actuators", PLANT_FILE, "--set", "env.sim.use_cuda_graph=False"])
    args = cli.check_args(ap, args)
    assert args.env_overrides == {"sim.use_cuda_graph": False, "actuator.file": PLANT_FILE}
    ap, args = parse(["--device", "cpu"])
    assert "actuator.file" not in cli.check_args(ap, args).env_overrides  # default: the robot's actuators.toml


def test_actuators_is_a_play_flag_too():
    ap, args = parse(["--device", "cpu", "--actuators", PLANT_FILE, "--seconds", "2"], play=True)
    args = cli.check_args(ap, args)
    assert args.env_overrides["actuator.file"] == PLANT_FILE and args.seconds == 2.0


def _unknown_effect_file(tmp_path):
    from legged_tendon import ROBOTS_DIR

    path = tmp_path / "unknown_effect.toml"
    path.write_text(f"""schema_version = 1
base = "{(ROBOTS_DIR / "tendon_biped" / "actuators.toml").as_posix()}"

[[effects]]
name = "warp_drive"
joint = "*"
x = {{ value = 1.0, unit = "1", source = "test: no such effect" }}
""")
    return path


@pytest.mark.parametrize("script", [train_script, play_script], ids=["train", "play"])
@pytest.mark.parametrize("case", ["missing", "unknown_effect"])
def test_bad_actuator_file_is_a_one_line_error_before_any_run_folder(capsys, tmp_path, monkeypatch, script, case):
    monkeypatch.chdir(tmp_path)  # a relative name is looked up here first
    if case == "missing":
        name, needles = "no_such_actuators.toml", ("no_such_actuators.toml",)
    else:
        name, needles = str(_unknown_effect_file(tmp_path)), ("unknown_effect.toml", "warp_drive")
    logs = tmp_path / "logs"
    with pytest.raises(SystemExit) as exc:
        script.main(["--device", "cpu", "--num_envs", "2", "--max_iterations", "1", "--actuators", name,
                     "--log_root", str(logs)])
    assert exc.value.code == 2
    errors = [ln for ln in capsys.readouterr().err.splitlines() if "error:" in ln]
    assert len(errors) == 1, errors
    for n in needles:
        assert n in errors[0], (n, errors[0])
    assert not logs.exists()  # nothing was created


# ---------------------------------------------------------------------------------------- one-line errors (issue 13)
def _run_script(script, argv: list[str], capsys) -> tuple[int, str]:
    """(exit status, stderr) of train.py / play.py main: argparse-style exits and returned codes alike."""
    try:
        code = script.main(argv)
    except SystemExit as exc:
        code = exc.code
    return code, capsys.readouterr().err


def _assert_one_line(err: str, *needles: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err  # no usage block, no traceback, no warning around it
    assert "error:" in lines[0] and "Traceback" not in err, err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


@pytest.mark.parametrize("script, prog", [(train_script, "train.py"), (play_script, "play.py")], ids=["train", "play"])
@pytest.mark.parametrize("item, needles", [
    ("env.rewards.scales.alvie=1.0", ("rewards.scales.alvie", "unknown reward term", "alive")),  # misspelled reward
    ("train.algorithm.learning_rate=fast", ("algorithm.learning_rate", "expected a number", "'fast'")),
    ("env.rewards.scales.jump_height=nan", ("rewards.scales.jump_height", "finite")),
    ("env.rewards.scales.alive=abc", ("rewards.scales.alive", "'abc'")),
    ("env.observations.policy=('dof_pos', 'dof_pso')", ("observations.policy", "dof_pso")),
    ("env.env.num_envs=inf", ("env.num_envs", "finite")),
])
def test_bad_set_values_are_one_line_before_any_run_folder(capsys, tmp_path, script, prog, item, needles):
    logs = tmp_path / "logs"
    code, err = _run_script(script, ["--device", "cpu", "--num_envs", "2", "--max_iterations", "1",
                                     "--set", item, "--log_root", str(logs)], capsys)
    assert code == 2
    line = _assert_one_line(err, *needles)
    assert line.startswith(f"{prog}: error: --set: ")
    assert not logs.exists()  # no run folder, not even an empty one


@pytest.mark.parametrize("script", [train_script, play_script], ids=["train", "play"])
def test_usage_errors_are_one_line(capsys, script):
    code, err = _run_script(script, ["--num_envs", "four", "--device", "cpu"], capsys)
    assert code == 2
    _assert_one_line(err, "--num_envs", "'four'")
    code, err = _run_script(script, ["--no_such_flag"], capsys)
    assert code == 2
    _assert_one_line(err, "--no_such_flag")


def _fake_run(root, name="2026-01-01_00-00-00_old", its=(0, 4)):
    run = root / "biped_jump" / name
    run.mkdir(parents=True)
    for it in its:
        torch.save({"iter": it, "infos": None}, run / f"model_{it}.pt")
    return run


@pytest.mark.parametrize("script", [train_script, play_script], ids=["train", "play"])
@pytest.mark.parametrize("case", ["no_run", "bad_load_run", "missing_checkpoint"])
def test_run_and_checkpoint_errors_are_one_line(capsys, tmp_path, script, case):
    run = _fake_run(tmp_path) if case != "no_run" else None
    argv = ["--device", "cpu", "--num_envs", "2", "--log_root", str(tmp_path)]
    argv += ["--resume"] if script is train_script else ["--seconds", "0.1"]
    needles = {"no_run": ("no runs with checkpoints",), "bad_load_run": ("--load_run", "'nope'"),
               "missing_checkpoint": ("--checkpoint", "model_7.pt does not exist")}[case]
    if case == "bad_load_run":
        argv += ["--load_run", "nope"]
    if case == "missing_checkpoint":
        argv += ["--load_run", str(run), "--checkpoint", "7"]
    before = sorted(p.name for p in tmp_path.rglob("*"))
    code, err = _run_script(script, argv, capsys)
    assert code == 2
    line = _assert_one_line(err, *needles)
    if script is train_script:
        assert line.startswith("train.py: error: --resume: ")
    assert sorted(p.name for p in tmp_path.rglob("*")) == before  # nothing created


def test_help_says_max_iterations_on_resume_means_more():
    text = " ".join(cli.base_parser("test").format_help().split())
    assert "with --resume: this many MORE iterations after the checkpoint's" in text
    assert "newest intact model_<it>.pt" in text
