"""Play a trained policy: metrics, policy export, rollout logs and a USD animation."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from legged_tendon.envs.base.config import resolve
from legged_tendon.envs.registry import get_task
from legged_tendon.measurements import write_log
from legged_tendon.rl.export import check_onnx, export_policy, policy_metadata
from legged_tendon.rl.figures import rollouts_figure
from legged_tendon.rl.metrics import format_metrics, jump_metrics
from legged_tendon.rl.rollout import record
from legged_tendon.rl.runner import Runner
from legged_tendon.rl.runs import (
    CheckpointError,
    clean_stray_tmp,
    find_checkpoint,
    find_run,
    load_checkpoint,
    write_json_atomic,
)


def eval_overrides(num_envs: int, nominal: bool) -> dict:
    """Evaluation settings: no observation noise, no pushes; ``nominal`` also disables model randomisation."""
    o = {"env.num_envs": num_envs, "observations.add_noise": False, "domain_rand.push_robots": False}
    if nominal:
        for k in ("randomize_friction", "randomize_base_mass", "randomize_motor_strength", "randomize_lambda",
                  "randomize_stiffness", "randomize_epsilon"):
            o[f"domain_rand.{k}"] = False
        o["domain_rand.action_delay_range"] = (0, 0)
    return o


def load_policy(task_name: str, run_dir: Path, ckpt: Path, env, device: str):
    """Runner with the run's saved train config and the checkpoint loaded; returns (runner, policy)."""
    train_cfg = json.loads((run_dir / "train_cfg.json").read_text())
    runner = Runner(env, train_cfg, log_dir=None, device=device)
    try:
        runner.load(str(ckpt), map_location=device)
    except Exception as exc:  # noqa: BLE001 - torch/pickle errors of a cut file, load_state_dict mismatches
        load_checkpoint(ckpt)  # a cut or corrupt file: CheckpointError naming it
        raise CheckpointError(f"{ckpt}: does not fit this task's networks/config: "
                              f"{' '.join(str(exc).split())[:200]}") from None
    return runner, runner.get_inference_policy(device)


def evaluate(task_name: str, run_dir: Path, ckpt: Path, overrides: dict, device: str, seconds: float,
             seed: int = 0, record_bodies: bool = False):
    """Build the task's env with ``overrides``, load the checkpoint, roll out ``seconds``.

    Returns (metrics, rollout, env, runner)."""
    task = get_task(task_name)
    env = task.env_class(resolve(task.env_cfg, overrides), device=device, seed=seed)
    runner, policy = load_policy(task_name, run_dir, ckpt, env, device)
    ro = record(env, lambda obs: policy(obs), int(round(seconds / env.dt)), record_bodies=record_bodies)
    return jump_metrics(ro), ro, env, runner


def play(args: argparse.Namespace, log_root: Path | None = None) -> dict:
    """Roll out, print metrics, export. Returns the metrics dict. ``log_root``: where runs live
    (default: the repository's logs/)."""
    task = get_task(args.task)
    train_cfg = resolve(task.train_cfg)
    experiment = args.experiment_name or train_cfg.runner.experiment_name
    run_dir = find_run(experiment, args.load_run, log_root)
    clean_stray_tmp(run_dir)  # temporaries of interrupted checkpoint writes (a live writer's are kept)
    ckpt = find_checkpoint(run_dir, args.checkpoint)  # the newest intact one; a bad one is skipped with a warning
    num_envs = args.num_envs or (64 if args.device.startswith("cuda") else 16)
    print(f"[play] {ckpt} on {num_envs} envs for {args.seconds} s")
    overrides = {**(getattr(args, "env_overrides", {}) or {}), **eval_overrides(num_envs, args.nominal)}
    metrics, ro, env, runner = evaluate(args.task, run_dir, ckpt, overrides,
                                        args.device, args.seconds, args.seed or 0, record_bodies=not args.no_usd)
    print(format_metrics(metrics))
    out = Path(args.export_dir) if args.export_dir else run_dir / "exported"
    out.mkdir(parents=True, exist_ok=True)
    paths = export_policy(runner, out, policy_metadata(env))
    obs_dim = int(env.get_observations()["policy"].shape[1])
    metrics["onnx_max_abs_diff"] = check_onnx(paths["onnx"], paths["jit"], obs_dim)
    print(f"[play] exported {paths['jit'].name}, {paths['onnx'].name} (onnx vs torch max |diff| "
          f"{metrics['onnx_max_abs_diff']:.2e})")
    for k in range(min(args.log_envs, num_envs)):
        log = ro.log(k, env.robot.name, env.joint_names, task=args.task, policy=str(ckpt))
        p = write_log(log, out / f"rollout_env{k}.{args.log_format}", overwrite=True)
        print(f"[play] rollout log {p}")
    if not args.no_usd:
        from legged_tendon.utils.usd_animation import write_usd_animation

        T = ro.body_q.shape[0]
        p = write_usd_animation(env.worlds.model, ro.body_q.reshape(T, -1, 7), fps=1.0 / env.dt,
                                path=out / "rollout.usda", num_worlds=1, overwrite=True)
        print(f"[play] USD animation {p}")
    if getattr(args, "video", False):
        from legged_tendon.rl.video import VideoError, write_rollout_video

        try:
            p = write_rollout_video(env.setup.mjcf_path, ro, list(env.joint_names), out / "rollout.mp4")
            print(f"[play] video {p} ({ro.num_steps} frames at {1.0 / env.dt:.0f} fps, env 0)")
        except VideoError as exc:
            print(f"[play] no video: {exc}")
    fig = rollouts_figure([(ro, args.task)], out / "rollout.png", f"{args.task}: {run_dir.name} / {ckpt.name}, env 0",
                          seconds=None)
    print(f"[play] plot {fig}")
    write_json_atomic(out / "metrics.json", {"checkpoint": str(ckpt), "task": args.task, "num_envs": num_envs,
                                             "seconds": args.seconds, "nominal": args.nominal, **metrics})
    return metrics


def add_play_args(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--seconds", type=float, default=10.0, help="rollout length, s")
    ap.add_argument("--nominal", action="store_true", help="disable model randomisation (nominal robot)")
    ap.add_argument("--export_dir", default=None, help="where exports go (default: <run>/exported)")
    ap.add_argument("--log_envs", type=int, default=1, help="write rollout logs for the first K envs")
    ap.add_argument("--log_format", default="npz", choices=["npz", "csv", "h5", "parquet"])
    ap.add_argument("--no_usd", action="store_true", help="skip the USD animation")
    ap.add_argument("--video", action="store_true",
                    help="also write rollout.mp4 (env 0; MuJoCo offscreen rendering, needs EGL or OSMesa: MUJOCO_GL)")
