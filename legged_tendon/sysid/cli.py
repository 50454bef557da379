"""Command line of the workbench (``legged_tendon/scripts/workbench.py``): subcommands

    generate   write a log from the model + hidden effect(s) + sensor pipeline
    compare    fit % of the model on a log (per channel; --per-joint; --backend newton: the whole robot)
    analyse    what the residuals depend on (no effect library needed)
    diagnose   ranked missing-effect candidates with evidence and the residual alarm
    refit      add one effect (--effect, --joint), fit it, print estimates; --export a fitted copy
    identify   the loop (diagnose -> add -> refit -> accept) until nothing is missing, with a verdict
    export     identify, then write the accepted effects into a copy of the actuator file (+ DR ranges)
    report     the whole loop as an HTML report (progress on stderr)
    coverage   validation on generated data: interval coverage over seeds for one effect
    effects    the effect library (built-in + user effects): stages, parameters with units and bounds

Every error is one line on stderr (``workbench.py: error: ...``, naming the flag, file or value) and exit
status 2: argparse's usage errors included, and output paths (--out, --json, --export) are checked before
any work is done. Python warnings (the log readers' ``LogWarning`` ...) are one ``warning: ...`` line on stderr
each, like the replay's own, while :func:`main` runs.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import warnings
from pathlib import Path
from typing import TextIO

from legged_tendon.assets.actuator_params import ActuatorParamsError
from legged_tendon.assets.robot_params import RobotParamsError, load_robot_params, robot_dir
from legged_tendon.measurements import LogError, write_log
from legged_tendon.utils.parser import OneLineParser

PROG = "workbench.py"


def _err(msg: str) -> int:
    print(f"{PROG}: error: {' '.join(str(msg).split())}", file=sys.stderr)
    return 2


def _progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _show_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                  file: TextIO | None = None, line: str | None = None) -> None:
    """``warnings.showwarning`` while the CLI runs: one ``warning: ...`` line on stderr like the replay's own warnings
    (no file:line, no source line); the category is named for warnings that are not ``UserWarning``s (the
    workbench's ``LogWarning`` is one), e.g. ``warning: RuntimeWarning: ...``."""
    text = " ".join(str(message).split())
    if not issubclass(category, UserWarning):
        text = f"{category.__name__}: {text}"
    _progress(f"warning: {text}")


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
        if not math.isfinite(out[k.strip()]):
            raise argparse.ArgumentTypeError(f"{k.strip()}: expected a finite number, got {v!r}")
    return out


def _positive(kind):
    def conv(text: str):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not v > 0 or not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"expected a finite value > 0, got {text!r}")
        return v
    return conv


def build_parser() -> argparse.ArgumentParser:
    ap = OneLineParser(prog=PROG, description="legged_tendon model-validation workbench: compare, "
                                 "diagnose, add and refit actuator effects on measurement logs")
    sub = ap.add_subparsers(dest="cmd", required=True)

    def common(p: argparse.ArgumentParser, log: bool = True) -> None:
        if log:
            p.add_argument("--log", required=True, nargs="+", metavar="FILE",
                           help="measurement log (.npz .csv .h5 .parquet .mcap); several: runs of one robot, "
                           "fitted and validated together (joined one after another, the step between two "
                           "left out like a gap)")
            p.add_argument("--topic-map", default=None,
                           help="MCAP logs: JSON/TOML file channel -> topic/field (+ joint_names), see docs/log_schema.md")
            p.add_argument("--column-map", default=None, metavar="FILE",
                           help="CSV logs in the robot's own column names: TOML/JSON file channel -> columns (+ robot, "
                           "joint_names, time, scale), no sidecar needed; see docs/log_schema.md")
            p.add_argument("--start", type=float, default=None, metavar="S",
                           help="use the log from S seconds after its first sample (default: its start)")
            p.add_argument("--end", type=float, default=None, metavar="S",
                           help="use the log up to S seconds after its first sample (default, or inf: its end)")
        p.add_argument("--robot", default="tendon_biped", help="robot folder under resources/robots")
        p.add_argument("--params", default=None, help="actuator parameter file (default: the robot's actuators.toml)")
        p.add_argument("--effects", action="append", default=[], metavar="FILE",
                       help="Python file with user effects to register first (repeatable; as $LEGGED_TENDON_EFFECTS; "
                            "an exported file names them itself in effect_modules)")
        p.add_argument("--velocity", choices=("offline", "logged"), default=None,
                       help="joint states the effects see: offline Savitzky-Golay estimate or as logged (default: "
                            "logged for a simulated rollout, else offline)")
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
    c.add_argument("--backend", choices=("actuator", "newton"), default="actuator",
                   help="actuator: the actuator-domain replay (default); newton: the whole robot by k-step "
                        "multiple shooting (its own options: workbench.py compare --backend newton --help)")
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

    a = sub.add_parser("analyse", help="what the residuals depend on (no effect library needed)")
    common(a)
    a.add_argument("--min-share", type=float, default=0.10, help="held-out share a regressor must explain")
    a.add_argument("--top", type=int, default=10)

    def loop_args(p: argparse.ArgumentParser) -> None:
        p.add_argument("--max-effects", type=int, default=None,
                       help="most rounds of the loop (default: until nothing is significant)")
        p.add_argument("--alpha", type=float, default=0.01, help="family-wise error rate (Holm)")
        p.add_argument("--strategy", choices=("single", "grouped"), default="single",
                       help="single: one (effect, joint) per round; grouped: one effect on every significant joint")

    i = sub.add_parser("identify", help="the loop until nothing is missing, with a verdict")
    common(i)
    loop_args(i)
    i.add_argument("--json", default=None, help="also write the verdict, ladder and estimates as JSON")

    e = sub.add_parser("export", help="identify, then write the accepted effects into a copy of the actuator file")
    common(e)
    loop_args(e)
    e.add_argument("--out", required=True, help="the fitted actuator file to write (e.g. actuators_fitted.toml)")
    e.add_argument("--overwrite", action="store_true")

    p = sub.add_parser("report", help="compare -> diagnose -> add -> refit -> HTML report")
    common(p)
    p.add_argument("--out", required=True, help="output folder (index.html + PNGs)")
    loop_args(p)
    p.add_argument("--overwrite", action="store_true", help="reuse a non-empty output folder")

    f = sub.add_parser("effects", help="list the effect library (or one effect in full: --effect NAME)")
    f.add_argument("--effect", default=None, metavar="NAME", help="print one effect in full (equation, parameters)")
    f.add_argument("--effects", action="append", default=[], metavar="FILE",
                   help="Python file with user effects to register first (repeatable; as $LEGGED_TENDON_EFFECTS)")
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

    log = read_replay_log(args.log, args.topic_map, args.start, args.end, column_map=args.column_map)
    params = load_params(args.robot, args.params)
    base = effects_from_params(params, log.joint_names)
    model = ActuatorBackend(params, base, _replay_config(args)).model(log, source=" + ".join(args.log))
    for w in model.data.warnings:  # units that look wrong, gaps in time: said once, before any result
        _progress(f"warning: {w}")
    return log, params, model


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


def _check_loop_args(args) -> str | None:
    if args.max_effects is not None and args.max_effects < 1:
        return f"--max-effects must be >= 1, got {args.max_effects}"
    if not 0 < args.alpha < 1:
        return f"--alpha must be in (0, 1), got {args.alpha}"
    return None


def _loop(args):
    from legged_tendon.sysid.workflow import run_loop

    log, params, model = _model(args)
    res = run_loop(model, strategy=args.strategy, max_rounds=args.max_effects, alpha=args.alpha, progress=_progress)
    return log, params, res


def _print_loop(res) -> None:
    for st in res.ladder[1:]:
        print(f"  {'accepted' if st.accepted else 'rejected'} {st.label[2:]}: held-out RSS -> {st.rss_held:.4g}"
              + (f" ({st.note})" if st.note else ""))
    if res.fit is not None:
        print(res.fit.format_text())
    print(f"{res.rounds} round(s) ({res.stop_reason}; limit {res.max_rounds or 'none: until nothing is significant'}), "
          f"{res.wall_s:.1f} s")
    print(f"verdict: {res.verdict.status}: {res.verdict.text}")


def cmd_analyse(args) -> int:
    from legged_tendon.sysid.residual_analysis import analyse

    if not 0 < args.min_share < 1:
        return _err(f"--min-share must be in (0, 1), got {args.min_share}")
    _, _, model = _model(args)
    print(analyse(model, min_share=args.min_share).format_text(args.top))
    return 0


def cmd_identify(args) -> int:
    if msg := _check_loop_args(args):
        return _err(msg)
    _, _, res = _loop(args)
    _print_loop(res)
    if args.json:
        v = res.verdict
        doc = {"verdict": {"status": v.status, "text": v.text, "unexplained": [f.text for f in v.unexplained],
                           "ambiguities": [a.text for a in v.ambiguities], "unidentified": list(v.unidentified)},
               "rounds": res.rounds, "stop_reason": res.stop_reason,
               "ladder": [{"label": s.label, "accepted": s.accepted, "rss_held": s.rss_held, "note": s.note}
                          for s in res.ladder],
               "estimates": [] if res.fit is None else [
                   {"label": e.label, "param": e.param, "unit": e.unit, "value": e.value, "ci": list(e.ci)}
                   for e in res.fit.estimates]}
        Path(args.json).write_text(json.dumps(doc, indent=1, default=float))
    return 0


def cmd_export(args) -> int:
    from legged_tendon.sysid.export import dr_ranges, export_params, report_id, write_dr_ranges
    from legged_tendon.sysid.workflow import trusted_instances

    if msg := _check_loop_args(args):
        return _err(msg)
    out = Path(args.out)
    if out.exists() and not args.overwrite:
        return _err(f"--out: {out} exists (pass --overwrite to replace it)")
    log, params, res = _loop(args)
    _print_loop(res)
    trusted, notes = trusted_instances(res.fit, log.joint_names)
    for n in notes:
        print(f"note: {n}")
    rid = report_id()
    est = [] if res.fit is None else [e for e in res.fit.estimates
                                      if any(e.label == i.label(log.joint_names) for i in trusted)]
    path, _ = export_params(params, trusted, est, log.joint_names, out, rid=rid, overwrite=args.overwrite)
    dr = write_dr_ranges(dr_ranges(est), out.with_name(out.stem + "_dr_ranges.toml"), rid) if est else None
    print(f"wrote {path} ({len(trusted)} effect(s))" + (f" and {dr}" if dr else "")
          + f"; train on it: python legged_tendon/scripts/train.py --task biped_jump --actuators {path}")
    return 0


def cmd_report(args) -> int:
    from legged_tendon.sysid.report import run_report

    if msg := _check_loop_args(args):
        return _err(msg)
    res = run_report(args.log, args.robot, args.out, params_path=args.params, config=_replay_config(args),
                     max_effects=args.max_effects, alpha=args.alpha, progress=_progress, overwrite=args.overwrite,
                     strategy=args.strategy, topic_map=args.topic_map, window=(args.start, args.end),
                     column_map=args.column_map)
    acc = [s.label for s in res.loop.accepted[1:]]
    print(f"report: {res.index} ({res.seconds:.1f} s); added: {', '.join(acc) if acc else 'nothing'}; "
          f"{res.loop.rounds} round(s), stop: {res.loop.stop_reason}")
    print(f"verdict: {res.loop.verdict.status}: {res.loop.verdict.text}")
    return 0


def cmd_coverage(args) -> int:
    from legged_tendon.sysid.report import load_params
    from legged_tendon.sysid.validation import coverage_study, format_coverage

    if args.seeds < 1:
        return _err(f"--seeds must be >= 1, got {args.seeds}")
    params = load_params(args.robot, args.params)
    robot = load_robot_params(robot_dir(args.robot) / "robot.toml")
    t = time.perf_counter()
    rows = coverage_study(params, robot, args.effect, args.joint, list(range(args.first_seed, args.first_seed + args.seeds)),
                         progress=_progress)
    print(format_coverage(args.effect, rows))
    print(f"({time.perf_counter() - t:.1f} s)")
    return 0


def _output_path_error(flag: str, value: str | None) -> str | None:
    """Why ``value`` cannot be written (folder missing, a folder itself), or None; checked before any work."""
    if not value:
        return None
    p = Path(value)
    if p.is_dir():
        return f"{flag}: {p} is a folder (expected a file name)"
    if not p.parent.is_dir():
        return f"{flag}: {p}: folder {p.parent} does not exist"
    return None


def _check_args(args) -> str | None:
    """Argument checks common to the subcommands (one message, or None)."""
    for name in ("top", "seeds"):
        v = getattr(args, name, None)
        if v is not None and v < 1:
            return f"--{name} must be >= 1, got {v}"
    for flag in ("json", "export", "out"):
        if args.cmd == "report" and flag == "out":  # a folder (run_report checks it)
            continue
        msg = _output_path_error(f"--{flag}", getattr(args, flag, None))
        if msg:
            return msg
    return None


def _os_error(exc: OSError) -> str:
    """``<file>: <reason>`` of an OSError (permission, a folder where a file was expected, ...)."""
    if exc.filename is not None:
        return f"{exc.filename}: {exc.strerror or exc}"
    return str(exc)


def cmd_effects(args) -> int:
    """The library as a table (name, stages, column kind, simulatable, parameters) or one effect in full."""
    import textwrap

    from legged_tendon.actuator.effects import effect_names, get_effect

    if args.effect is not None:
        eff = get_effect(args.effect)  # EffectError naming the known ones
        print(f"{eff.name}: {eff.title or eff.name}")
        print(f"  stages {', '.join(eff.stages)}; one per {eff.index}; seen in {', '.join(eff.channels)}; "
              f"{'simulatable (Warp stages)' if eff.simulatable() else 'workbench only (no Warp stages)'}")
        for line in textwrap.wrap(eff.description or "(no description)", 100):
            print(f"  {line}")
        print(f"  excitation that shows it: {eff.excitation}")
        for p in eff.params:
            tag = " (integer)" if p.discrete else ""
            print(f"  {p.name:<10} {p.unit:<10} bounds [{p.lower:g}, {p.upper:g}]  null {p.null:g}{tag}  {p.doc}")
        return 0
    print(f"{'effect':<24} {'stages':<22} {'per':<6} {'sim':<4} parameters (unit)")
    for name in effect_names():
        eff = get_effect(name)
        pars = ", ".join(f"{p.name} ({p.unit})" for p in eff.params)
        print(f"{name:<24} {','.join(eff.stages):<22} {eff.index:<6} {'yes' if eff.simulatable() else 'no':<4} {pars}")
    print("(workbench.py effects --effect NAME: the equation and the bounds; docs/workbench.md: adding your own)")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    if msg := _check_args(args):
        return _err(msg)
    if getattr(args, "end", None) == math.inf:  # --end inf: to the log's end (NaN and negative: refused later)
        args.end = None
    with warnings.catch_warnings():  # the hook is the CLI's only: restored on return, never set on import
        warnings.showwarning = _show_warning
        return _dispatch(args)


def _dispatch(args: argparse.Namespace) -> int:
    from legged_tendon.actuator.effects import EffectError
    from legged_tendon.sysid.export import ExportError

    try:
        if getattr(args, "effects", None):  # user effect files, before any actuator file is read
            from legged_tendon.actuator.effects import load_effect_modules

            load_effect_modules(args.effects, where="--effects")
        return {"generate": cmd_generate, "compare": cmd_compare, "analyse": cmd_analyse, "diagnose": cmd_diagnose,
                "refit": cmd_refit, "identify": cmd_identify, "export": cmd_export, "report": cmd_report,
                "coverage": cmd_coverage, "effects": cmd_effects}[args.cmd](args)
    except (LogError, EffectError, ActuatorParamsError, RobotParamsError, ExportError, ValueError) as exc:
        return _err(str(exc))
    except BrokenPipeError:  # output piped into head & co.
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - keep Python from failing at exit
        return 0
    except OSError as exc:  # a missing, unreadable or unwritable file or folder (the message names it)
        return _err(_os_error(exc))
