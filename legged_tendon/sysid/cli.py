"""Command line of the workbench (``legged_tendon/scripts/workbench.py``): subcommands

    generate   write a log from the model + hidden effect(s) + sensor pipeline
    compare    fit % of the model on a log (per channel; --per-joint)
    diagnose   ranked missing-effect candidates with evidence and the residual alarm
    refit      add one effect (--effect, --joint), fit it, print estimates; --export a fitted copy
    report     the whole loop as an HTML report (progress on stderr)
    coverage   validation on generated data: interval coverage over seeds for one effect

Every error is one line on stderr (``workbench.py: error: ...``) and exit status 2.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from legged_tendon.assets.actuator_params import ActuatorParamsError
from legged_tendon.assets.robot_params import RobotParamsError, load_robot_params, robot_dir
from legged_tendon.measurements import LogError, write_log

PROG = "workbench.py"


def _err(msg: str) -> int:
    print(f"{PROG}: error: {' '.join(str(msg).split())}", file=sys.stderr)
    return 2


def _progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _params_arg(text: str) -> dict[str, float]:
    out = {}
    for item in filter(None, (s.strip() for s in text.split(","))):
        if "=" not in item:
            raise argparse.ArgumentTypeError(f"expected name=value pairs separated by commas, got {item!r}")
        k, v = item.split("=", 1)
        try:
            out[k.strip()] = float(v)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{k.strip()}: {v!r} is not a number") from None
    return out


def _positive(kind):
    def conv(text: str):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not v > 0:
            raise argparse.ArgumentTypeError(f"expected a value > 0, got {text!r}")
        return v
    return conv


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=PROG, description="legged_tendon model-validation workbench: compare, "
                                 "diagnose, add and refit actuator effects on measurement logs")
    sub = ap.add_subparsers(dest="cmd", required=True)

    def common(p: argparse.ArgumentParser, log: bool = True) -> None:
        if log:
            p.add_argument("--log", required=True, help="measurement log (.npz .csv .h5 .parquet)")
        p.add_argument("--robot", default="tendon_biped", help="robot folder under resources/robots")
        p.add_argument("--params", default=None, help="actuator parameter file (default: the robot's actuators.toml)")
        p.add_argument("--velocity", choices=("offline", "logged"), default="offline",
                       help="joint states the effects see: offline Savitzky-Golay estimate or as logged")
        p.add_argument("--elastic", choices=("none", "residual", "stretch"), default=None,
                       help="encoder convention (default: the log's conventions.tendon_stretch, else none)")
        p.add_argument("--sensor-delay", type=float, default=None,
                       help="sensor delay in s (default: the log's sensor_pipeline.delay_s, else 0)")

    g = sub.add_parser("generate", help="generate a log with hidden effect(s)")
    g.add_argument("--robot", default="tendon_biped")
    g.add_argument("--params", default=None, help="actuator parameter file (default: the robot's)")
    g.add_argument("--effect", action="append", default=[], help="effect to hide (repeatable; none: nominal data)")
    g.add_argument("--joint", action="append", default=[], help="joint of each --effect (e.g. left_knee_pitch)")
    g.add_argument("--effect-params", action="append", default=[], type=_params_arg,
                   help="parameters of each --effect, e.g. F_c=2,b=0.5 (default: random)")
    g.add_argument("--from-log", default=None, help="take q, qd, tau_cmd from this log (e.g. a play.py rollout)")
    g.add_argument("--duration", type=_positive(float), default=12.0, help="s (scripted excitation)")
    g.add_argument("--rate", type=_positive(float), default=500.0, help="Hz (scripted excitation)")
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--elastic", choices=("none", "residual", "stretch"), default="stretch")
    g.add_argument("--out", required=True, help="output log file")
    g.add_argument("--overwrite", action="store_true")

    c = sub.add_parser("compare", help="fit %% of the model on a log")
    common(c)
    c.add_argument("--per-joint", action="store_true", help="also list every joint")
    c.add_argument("--json", default=None, help="also write the fit table as JSON")

    d = sub.add_parser("diagnose", help="rank missing-effect candidates")
    common(d)
    d.add_argument("--alpha", type=float, default=0.01, help="family-wise error rate (Holm)")
    d.add_argument("--top", type=int, default=10)

    r = sub.add_parser("refit", help="add one effect and fit it")
    common(r)
    r.add_argument("--effect", required=True)
    r.add_argument("--joint", required=True)
    r.add_argument("--export", default=None, help="write the fitted parameters into this copy of actuators.toml")
    r.add_argument("--overwrite", action="store_true")

    p = sub.add_parser("report", help="compare -> diagnose -> add -> refit -> HTML report")
    common(p)
    p.add_argument("--out", required=True, help="output folder (index.html + PNGs)")
    p.add_argument("--max-effects", type=int, default=3)
    p.add_argument("--alpha", type=float, default=0.01)
    p.add_argument("--overwrite", action="store_true", help="reuse a non-empty output folder")

    v = sub.add_parser("coverage", help="interval coverage over seeds on generated data")
    v.add_argument("--robot", default="tendon_biped")
    v.add_argument("--params", default=None)
    v.add_argument("--effect", required=True)
    v.add_argument("--joint", default="left_knee_pitch")
    v.add_argument("--seeds", type=int, default=10)
    v.add_argument("--first-seed", type=int, default=100)
    return ap


def _replay_config(args):
    from legged_tendon.sysid.data import ReplayConfig

    return ReplayConfig(velocity=args.velocity, elastic=args.elastic, sensor_delay=args.sensor_delay)


def _model(args):
    from legged_tendon.actuator.spec import effects_from_params
    from legged_tendon.sysid.replay import ActuatorBackend
    from legged_tendon.sysid.report import load_params, read_replay_log

    log = read_replay_log(args.log)
    params = load_params(args.robot, args.params)
    base = effects_from_params(params, log.joint_names)
    return log, params, ActuatorBackend(params, base, _replay_config(args)).model(log, source=args.log)


def cmd_generate(args) -> int:
    from legged_tendon.measurements import read_log
    from legged_tendon.sysid.excitation import ExcitationConfig
    from legged_tendon.sysid.generate import GeneratorConfig, HiddenEffect, generate
    from legged_tendon.sysid.report import load_params

    if args.joint and len(args.joint) != len(args.effect):
        return _err(f"--joint: give one per --effect ({len(args.effect)} effects, {len(args.joint)} joints)")
    if args.effect_params and len(args.effect_params) != len(args.effect):
        return _err("--effect-params: give one per --effect")
    joints = args.joint or ["left_knee_pitch"] * len(args.effect)
    eparams = args.effect_params or [None] * len(args.effect)
    hidden = [HiddenEffect(e, j, p) for e, j, p in zip(args.effect, joints, eparams) if e != "none"]
    params = load_params(args.robot, args.params)
    robot = load_robot_params(robot_dir(args.robot) / "robot.toml")
    src = read_log(args.from_log, required=["q", "qd", "tau_cmd"]) if args.from_log else None
    cfg = GeneratorConfig(excitation=ExcitationConfig(duration=args.duration, rate_hz=args.rate),
                          elastic=args.elastic, seed=args.seed)
    log = generate(params, robot, hidden, cfg, source_log=src)
    path = write_log(log, args.out, overwrite=args.overwrite)
    h = log.meta["hidden_effect"]
    print(f"wrote {path}: {log.num_samples} samples at {log.rate_hz:g} Hz; hidden: "
          + ("none" if not h["effects"] else "; ".join(f"{e['name']}@{e['joint']} "
             + ", ".join(f"{k}={v:.5g}" for k, v in e["params"].items()) for e in h["effects"])))
    return 0


def cmd_compare(args) -> int:
    from legged_tendon.sysid.compare import compare_prediction
    from legged_tendon.sysid.replay import prediction_of

    _, _, model = _model(args)
    res = compare_prediction(prediction_of(model))
    print(res.format_text(per_joint=args.per_joint))
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": res.rows, "checks": res.checks}, indent=1, default=float))
    return 0


def cmd_diagnose(args) -> int:
    from legged_tendon.sysid.diagnose import diagnose

    if not 0 < args.alpha < 1:
        return _err(f"--alpha must be in (0, 1), got {args.alpha}")
    _, _, model = _model(args)
    diag = diagnose(model, alpha=args.alpha, progress=_progress)
    print(diag.format_text(args.top))
    for c in diag.candidates[:3]:
        if c.evidence is not None:
            print(f"evidence {c.label}: {c.evidence.text}")
    return 0


def cmd_refit(args) -> int:
    from legged_tendon.sysid.export import export_params, report_id
    from legged_tendon.sysid.workflow import evaluate_step, fit_effect

    log, params, model = _model(args)
    before = evaluate_step(model, "before")
    fit = fit_effect(model, args.effect, args.joint)
    after = evaluate_step(model.with_instances(fit.instances), "after", fit)
    print(fit.format_text())
    print(f"held-out RMS (noise units): {before.held_rms:.4g} -> {after.held_rms:.4g}; "
          f"dAIC {after.aic - before.aic:.1f}, dBIC {after.bic - before.bic:.1f}")
    if args.export:
        path, _ = export_params(params, fit.instances, fit.estimates, log.joint_names, args.export,
                                rid=report_id(), overwrite=args.overwrite)
        print(f"wrote {path}")
    return 0


def cmd_report(args) -> int:
    from legged_tendon.sysid.report import run_report

    if args.max_effects < 1:
        return _err(f"--max-effects must be >= 1, got {args.max_effects}")
    res = run_report(args.log, args.robot, args.out, params_path=args.params, config=_replay_config(args),
                     max_effects=args.max_effects, alpha=args.alpha, progress=_progress, overwrite=args.overwrite)
    acc = [s.label for s in res.loop.accepted[1:]]
    print(f"report: {res.index} ({res.seconds:.1f} s); added: {', '.join(acc) if acc else 'nothing'}; "
          f"stop: {res.loop.stop_reason}")
    return 0


def cmd_coverage(args) -> int:
    from legged_tendon.sysid.report import load_params
    from legged_tendon.sysid.validation import coverage_study, format_coverage

    if args.seeds < 1:
        return _err(f"--seeds must be >= 1, got {args.seeds}")
    params = load_params(args.robot, args.params)
    robot = load_robot_params(robot_dir(args.robot) / "robot.toml")
    t = time.perf_counter()
    rows = coverage_study(params, robot, args.effect, args.joint, list(range(args.first_seed, args.first_seed + args.seeds)))
    print(format_coverage(args.effect, rows))
    print(f"({time.perf_counter() - t:.1f} s)")
    return 0


def main(argv: list[str] | None = None) -> int:
    from legged_tendon.actuator.effects import EffectError
    from legged_tendon.sysid.export import ExportError

    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        return {"generate": cmd_generate, "compare": cmd_compare, "diagnose": cmd_diagnose, "refit": cmd_refit,
                "report": cmd_report, "coverage": cmd_coverage}[args.cmd](args)
    except (LogError, EffectError, ActuatorParamsError, RobotParamsError, ExportError, FileNotFoundError,
            FileExistsError, ValueError) as exc:
        return _err(str(exc))
    except BrokenPipeError:  # output piped into head & co.
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - keep Python from failing at exit
        return 0
