"""End to end on the CPU: a 2-iteration PPO run of biped_jump with 4 envs (scripts/train.py, logs
under a temporary folder), then play (metrics, TorchScript + ONNX export, rollout log, USD animation)
on that run, and ``--resume`` of that run. The ONNX export is checked with onnxruntime here against
the TorchScript export and the runner's policy on real observations, independently of
``export.check_onnx``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from legged_tendon.measurements import read_log
from legged_tendon.rl.play import add_play_args, load_policy, play
from legged_tendon.scripts import train as train_script
from legged_tendon.utils.cli import base_parser, check_args

NUM_ENVS = 4
ITERATIONS = 2
SEED = 11
PLAY_SECONDS = 0.6  # 30 control steps of 0.02 s
PLAY_ENVS = 2
# third-party deprecations raised inside rsl_rl's exporters (torch.jit.script/load, torch.onnx)
pytestmark = [pytest.mark.filterwarnings("ignore:`torch.jit.*:DeprecationWarning"),
              pytest.mark.filterwarnings("ignore:.*LeafSpec.*:FutureWarning")]
JOINT_NAMES = [f"{leg}_{j}" for leg in ("left", "right")
               for j in ("hip_pitch", "hip_roll", "hip_yaw", "knee_pitch", "ankle_pitch")]


def cli_args(argv: list[str], with_play: bool = False):
    ap = base_parser("test")
    if with_play:
        add_play_args(ap)
    return check_args(ap, ap.parse_args(argv))


TRAIN_ARGV = ["--task", "biped_jump", "--num_envs", str(NUM_ENVS), "--max_iterations", str(ITERATIONS),
              "--device", "cpu", "--run_name", "test", "--seed", str(SEED)]


@pytest.fixture(scope="module")
def log_root(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("logs")


@pytest.fixture(scope="module")
def run_dir(log_root) -> Path:
    assert train_script.main(TRAIN_ARGV + ["--log_root", str(log_root)]) == 0
    runs = list((log_root / "biped_jump").iterdir())  # logs/<experiment>/<stamp>_<run_name>
    assert len(runs) == 1 and runs[0].is_dir(), runs
    return runs[0]


@pytest.fixture(scope="module")
def played(run_dir, tmp_path_factory):
    export = tmp_path_factory.mktemp("export")
    args = cli_args(["--task", "biped_jump", "--device", "cpu", "--num_envs", str(PLAY_ENVS),
                     "--load_run", str(run_dir), "--export_dir", str(export), "--seconds", str(PLAY_SECONDS),
                     "--nominal", "--video"], with_play=True)
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        metrics = play(args)
    PLAY_STDOUT.append(out.getvalue())
    return export, metrics


PLAY_STDOUT: list[str] = []  # what the played fixture's play() printed


# ---------------------------------------------------------------------------------------- train
def test_run_folder_contents(run_dir):
    assert run_dir.name.endswith("_test")
    models = sorted(p.name for p in run_dir.glob("model_*.pt"))
    assert models == ["model_0.pt", f"model_{ITERATIONS - 1}.pt"]  # save_interval 50: first and last
    for name in ("env_cfg.json", "train_cfg.json", "args.json"):
        assert (run_dir / name).is_file(), name
    assert list(run_dir.rglob("events.out.tfevents.*")), "no tensorboard events file"
    assert not list(run_dir.rglob("*.tmp")), "temporary files left behind"


def test_saved_configs(run_dir):
    env_cfg = json.loads((run_dir / "env_cfg.json").read_text())
    assert env_cfg["env"]["num_envs"] == NUM_ENVS
    assert env_cfg["actuator"]["model"] == "coupled" and env_cfg["jump"]["period"] == 0.9
    train_cfg = json.loads((run_dir / "train_cfg.json").read_text())
    assert train_cfg["obs_groups"] == {"actor": ["policy"], "critic": ["critic"]}
    assert train_cfg["actor"]["hidden_dims"] == [256, 256, 128]
    assert train_cfg["algorithm"]["learning_rate"] == 3.0e-4
    assert env_cfg["actuator"]["file"] is None  # the robot's own actuators.toml
    assert env_cfg["sim"]["physics_dt"] == 0.005 and "dt" not in env_cfg["sim"]
    args = json.loads((run_dir / "args.json").read_text())
    assert args["task"] == "biped_jump" and args["iterations"] == ITERATIONS and args["device"] == "cpu"
    assert args["seed"] == SEED and args["num_envs"] == NUM_ENVS and args["resume_from"] is None


def test_args_json_records_the_command_line(run_dir, log_root):
    args = json.loads((run_dir / "args.json").read_text())
    assert args["argv"] == TRAIN_ARGV + ["--log_root", str(log_root)]


def test_tensorboard_has_scalars(run_dir):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    files = sorted(run_dir.rglob("events.out.tfevents.*"))
    acc = EventAccumulator(str(files[0].parent))
    acc.Reload()
    tags = acc.Tags()["scalars"]
    reward_tags = [t for t in tags if "rew_alive" in t]
    assert reward_tags, f"no episode reward scalars in {tags}"
    assert len(acc.Scalars(reward_tags[0])) == ITERATIONS


def test_tensorboard_has_the_env_counters(run_dir):
    """rsl-rl-lib logs one of the env's log dicts (extras["episode"], else extras["log"]); the Runner hands it
    both, so the bad-state and non-finite-action counters of extras["log"] are in the event file."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(min(run_dir.rglob("events.out.tfevents.*")).parent))
    acc.Reload()
    for tag in ("/sim/bad_state_resets", "/actuator/nonfinite_action_steps", "/bound/over_share",
                "/bound/torque_overshoot", "/jump/apex_gain"):
        assert tag in acc.Tags()["scalars"], acc.Tags()["scalars"]
        values = [e.value for e in acc.Scalars(tag)]
        assert len(values) == ITERATIONS and all(v >= 0 for v in values), (tag, values)


def test_nonfinite_actions_are_counted_per_env_and_reach_tensorboard(tmp_path, monkeypatch):
    """A policy whose action for env 1 has a NaN entry every step: the env counts one env-step per step for
    env 1 only (extras["nonfinite_action_steps_per_env"]), the total in extras["log"], and tensorboard shows the
    total at the end of each iteration."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    import legged_tendon.rl.train as train_mod

    made = {}

    class NaNForEnv1(train_mod.Runner):
        def __init__(self, env, *a, **k):
            step = env.step

            def step_with_nan(actions):
                actions = actions.clone()
                actions[1, 3] = float("nan")
                return step(actions)

            env.step = step_with_nan
            super().__init__(env, *a, **k)
            made["env"] = env

    monkeypatch.setattr(train_mod, "Runner", NaNForEnv1)
    steps, iters = 4, 2
    run = train_mod.train_task("biped_jump", device="cpu", num_envs=NUM_ENVS, iterations=iters, log_root=tmp_path,
                               train_overrides={"runner.num_steps_per_env": steps, "algorithm.num_learning_epochs": 1,
                                                "algorithm.num_mini_batches": 1}, progress=lambda m: None)
    env = made["env"]
    per_env = env.extras["nonfinite_action_steps_per_env"]
    assert per_env.shape == (NUM_ENVS,) and per_env.tolist() == [0, steps * iters, 0, 0]
    assert float(env.extras["log"]["/actuator/nonfinite_action_steps"]) == steps * iters == int(per_env.sum())
    acc = EventAccumulator(str(run))
    acc.Reload()
    logged = [(e.step, e.value) for e in acc.Scalars("/actuator/nonfinite_action_steps")]
    assert logged == [(it, float(steps * (it + 1))) for it in range(iters)]


def test_checkpoints_load(run_dir):
    for it in (0, ITERATIONS - 1):
        ck = torch.load(run_dir / f"model_{it}.pt", weights_only=False, map_location="cpu")
        assert ck["iter"] == it
        assert {"actor_state_dict", "critic_state_dict", "optimizer_state_dict"} <= set(ck)
    first = torch.load(run_dir / "model_0.pt", weights_only=False)["actor_state_dict"]
    last = torch.load(run_dir / f"model_{ITERATIONS - 1}.pt", weights_only=False)["actor_state_dict"]
    assert any(not torch.equal(first[k], last[k]) for k in first), "training changed no actor weight"


# ---------------------------------------------------------------------------------------- play
def test_play_exports(played):
    export, _ = played
    for name in ("policy.pt", "policy.onnx", "rollout_env0.npz", "metrics.json", "rollout.usda", "rollout.png"):
        assert (export / name).is_file(), name
    assert not list(export.rglob("*.tmp"))
    assert (export / "rollout.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_play_video_or_one_line_why_not(played):
    """--video: rollout.mp4 where MuJoCo gets an OpenGL context; in this process MuJoCo may have been imported
    with MUJOCO_GL=disable (as CI sets it), then no file and the reason (tests/test_video.py renders one)."""
    export, _ = played
    mp4 = export / "rollout.mp4"
    printed = PLAY_STDOUT[0]
    if mp4.exists():
        assert mp4.read_bytes()[4:8] == b"ftyp" and mp4.stat().st_size > 1000
        assert f"[play] video {mp4}" in printed
    else:
        lines = [ln for ln in printed.splitlines() if ln.startswith("[play] no video:")]
        assert len(lines) == 1 and "no OpenGL context for MuJoCo's offscreen renderer" in lines[0], printed[-2000:]
    assert not list(export.glob("*.tmp.mp4"))


def test_play_rollout_log(played, run_dir):
    export, _ = played
    log = read_log(export / "rollout_env0.npz", required=["q", "qd", "tau_j", "tau_j_safe"])
    steps = round(PLAY_SECONDS / 0.02)
    t = log["time"]
    assert t.shape == (steps,)
    np.testing.assert_allclose(np.diff(t), 0.02, rtol=1e-9)
    for ch in ("q", "qd", "tau_j", "tau_j_safe"):
        assert log[ch].shape == (steps, 10), ch
        assert np.isfinite(log[ch]).all(), ch
    assert (log["tau_j_safe"] >= 0).all()
    assert np.abs(log["tau_j"]).max() > 0
    assert list(log.meta["joint_names"]) == JOINT_NAMES
    assert log.meta["robot"] == "tendon_biped"


def test_play_metrics(played, run_dir):
    export, metrics = played
    saved = json.loads((export / "metrics.json").read_text())
    assert saved["checkpoint"] == str(run_dir / f"model_{ITERATIONS - 1}.pt")
    assert saved["task"] == "biped_jump" and saved["num_envs"] == PLAY_ENVS and saved["nominal"] is True
    for k in ("apex_gain", "flight_time", "landing_success", "over_bound_share", "peak_joint_power"):
        assert np.isfinite(saved[k]) and saved[k] == pytest.approx(metrics[k]), k
    assert 0.0 <= saved["over_bound_share"] <= 1.0
    assert saved["onnx_max_abs_diff"] < 1e-4


def test_play_usd_animation(played):
    from pxr import Usd

    export, _ = played
    stage = Usd.Stage.Open(str(export / "rollout.usda"))
    steps = round(PLAY_SECONDS / 0.02)
    assert stage.GetTimeCodesPerSecond() == pytest.approx(50.0)
    assert stage.GetEndTimeCode() - stage.GetStartTimeCode() == pytest.approx(steps - 1)
    assert stage.GetPrimAtPath("/rollout/world_0").IsValid()
    assert not stage.GetPrimAtPath("/rollout/world_1").IsValid()  # only env 0 is written


# ---------------------------------------------------------------------------------------- ONNX
@pytest.fixture(scope="module")
def loader_env():
    from legged_tendon.envs.registry import make_env

    env, _ = make_env("biped_jump", {"env.num_envs": NUM_ENVS, "observations.add_noise": False}, device="cpu", seed=5)
    return env


def test_onnx_matches_torchscript_and_runner_policy(played, run_dir, loader_env):
    import onnxruntime as ort

    export, _ = played
    env = loader_env
    gen = torch.Generator().manual_seed(0)
    for _ in range(5):
        obs, *_ = env.step(0.3 * (2 * torch.rand(NUM_ENVS, 10, generator=gen) - 1))
    _, policy = load_policy("biped_jump", run_dir, run_dir / f"model_{ITERATIONS - 1}.pt", env, "cpu")
    with torch.inference_mode():
        want = policy(obs).numpy()
    x = obs["policy"].numpy()
    # out-of-distribution observations too (exercise the normaliser)
    x_all = np.concatenate([x, np.random.default_rng(1).normal(0.0, 3.0, size=(8, x.shape[1])).astype(np.float32)])
    jit = torch.jit.load(str(export / "policy.pt"))
    with torch.inference_mode():
        got_jit = jit(torch.from_numpy(x_all)).numpy()
    sess = ort.InferenceSession(str(export / "policy.onnx"), providers=["CPUExecutionProvider"])
    assert [i.name for i in sess.get_inputs()] == ["obs"]
    got_onnx = np.concatenate([sess.run(None, {"obs": x_all[i:i + 1]})[0] for i in range(len(x_all))])
    assert got_onnx.shape == (len(x_all), 10)
    np.testing.assert_allclose(got_jit[:NUM_ENVS], want, atol=1e-5, rtol=1e-5)
    np.testing.assert_allclose(got_onnx, got_jit, atol=1e-5, rtol=1e-5)
    assert np.abs(want).max() > 1e-3  # not a zero policy
    # the normaliser is in the exports: the raw MLP on un-normalised observations would differ
    runner_mlp_raw = policy.mlp(torch.from_numpy(x)).detach().numpy()
    assert np.abs(runner_mlp_raw - want).max() > 1e-4


# ---------------------------------------------------------------------------------------- resume
def test_resume_continues_the_run_in_a_new_folder(run_dir, log_root):
    last = run_dir / f"model_{ITERATIONS - 1}.pt"
    before = {p.name for p in run_dir.iterdir()}
    assert train_script.main(["--task", "biped_jump", "--num_envs", str(NUM_ENVS), "--max_iterations", "1",
                              "--device", "cpu", "--run_name", "resumed", "--resume", "--load_run", str(run_dir),
                              "--log_root", str(log_root)]) == 0
    assert {p.name for p in run_dir.iterdir()} == before  # the resumed run writes elsewhere
    new = [d for d in (log_root / "biped_jump").iterdir() if d.name.endswith("_resumed")]
    assert len(new) == 1
    args = json.loads((new[0] / "args.json").read_text())
    assert args["resume_from"] == str(last) and args["iterations"] == 1
    # rsl_rl continues after the loaded iteration: one more iteration is iteration ITERATIONS
    assert sorted(p.name for p in new[0].glob("model_*.pt")) == [f"model_{ITERATIONS}.pt"]
    ck = torch.load(new[0] / f"model_{ITERATIONS}.pt", weights_only=False, map_location="cpu")
    assert ck["iter"] == ITERATIONS
    old = torch.load(last, weights_only=False, map_location="cpu")["actor_state_dict"]
    n = lambda sd: int(sd["obs_normalizer.count"])
    assert n(ck["actor_state_dict"]) > n(old) > 0  # warm start: the normaliser statistics carried on


def test_resume_without_checkpoints_is_a_one_line_error(capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        train_script.main(["--device", "cpu", "--resume", "--log_root", str(tmp_path)])
    assert exc.value.code == 2
    errors = [ln for ln in capsys.readouterr().err.splitlines() if "error:" in ln]
    assert len(errors) == 1 and "--resume" in errors[0] and "no runs with checkpoints" in errors[0]
    assert list(tmp_path.iterdir()) == []
