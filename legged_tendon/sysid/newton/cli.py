"""``workbench.py compare --backend {actuator,newton}``: the whole-robot compare on the command line.

    python legged_tendon/scripts/workbench.py compare --backend newton --log rollout.npz --k 20
    python legged_tendon/scripts/workbench.py compare --backend newton --log rollout.npz --k 20 \\
        --candidate strength=0.8 --candidate strength=0.9 --candidate strength=1.0

``--backend actuator`` (or no ``--backend``) is the actuator-domain compare of ``sysid.cli``. With
several ``--candidate`` the table shows the candidate with the lowest training cost and all
candidates ranked by held-out cost. Errors: one line on stderr, exit status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from legged_tendon.utils.parser import OneLineParser

PROG = "workbench.py compare"


def _err(msg: str) -> int:
    print(f"{PROG}: error: {' '.join(str(msg).split())}", file=sys.stderr)
    return 2


def _candidate(text: str) -> dict:
    """``strength=0.9,K=6e5,coulomb_viscous@left_knee_pitch.F_c=2`` -> a candidate dict (effect parameters
    nested under ``<effect>@<joint>``)."""
    out: dict = {}
    for item in filter(None, (s.strip() for s in text.split(","))):
        if "=" not in item:
            raise argparse.ArgumentTypeError(f"expected name=value pairs separated by commas, got {item!r}")
        k, v = (s.strip() for s in item.split("=", 1))
        try:
            x = float(v)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{k}: {v!r} is not a number") from None
        if "@" in k:
            label, dot, param = k.rpartition(".")
            if not dot or not label or not param:
                raise argparse.ArgumentTypeError(f"{k}: an effect parameter is <effect>@<joint>.<parameter>")
            out.setdefault(label, {})[param] = x
        else:
            out[k] = x
    return out


def build_parser() -> argparse.ArgumentParser:
    ap = OneLineParser(prog=PROG, description="whole-robot compare by k-step multiple shooting in Newton")
    ap.add_argument("--backend", choices=("actuator", "newton"), required=True)
    ap.add_argument("--log", required=True, nargs="+", metavar="FILE",
                    help="log with q, qd, base_pos, base_quat, base_lin_vel, base_ang_vel and q_target (P mode) or "
                    "tau_cmd (T mode); several: runs joined one after another (the step between two is a gap)")
    ap.add_argument("--start", type=float, default=None, metavar="S",
                    help="use the log from S seconds after its first sample (default: its start)")
    ap.add_argument("--end", type=float, default=None, metavar="S",
                    help="use the log up to S seconds after its first sample (default: its end)")
    ap.add_argument("--k", type=int, default=20, help="samples per shooting window")
    ap.add_argument("--task", default=None, help="task config for chain and physics (default: the log's task)")
    ap.add_argument("--params", default=None, help="actuator parameter file (default: the task robot's)")
    ap.add_argument("--control-type", choices=("P", "T"), default=None, help="default: the task's")
    ap.add_argument("--command-timing", choices=("end", "start"), default=None,
                    help="end: row t's command drove the motion into sample t (rollouts); start: applied from t on")
    ap.add_argument("--candidate", action="append", type=_candidate, default=[],
                    help="candidate parameters, e.g. strength=0.9,K=6e5 or coulomb_viscous@left_knee_pitch.F_c=2 "
                         "(repeatable; default: nominal)")
    ap.add_argument("--device", default=None, help="Warp device (default: cuda:0 if present, else cpu)")
    ap.add_argument("--per-joint", action="store_true", help="also list every joint / axis")
    ap.add_argument("--json", default=None, help="also write the fit tables and candidate costs as JSON")
    return ap


def main(argv: list[str]) -> int:
    """Run ``compare`` with a ``--backend`` (argv without the subcommand name)."""
    pre = OneLineParser(add_help=False)
    pre.add_argument("--backend", choices=("actuator", "newton"))
    known, rest = pre.parse_known_args(argv)
    if known.backend == "actuator":
        from legged_tendon.sysid.cli import main as cli_main

        return cli_main(["compare"] + rest)
    args = build_parser().parse_args(argv)
    from legged_tendon.utils.warp_log import quiet_warp

    quiet_warp()  # no init banner or module-load lines
    from legged_tendon.assets.actuator_params import ActuatorParamsError, load_actuator_params
    from legged_tendon.envs.base.config import ConfigError
    from legged_tendon.measurements import LogError, read_log
    from legged_tendon.measurements.concat import concat_logs
    from legged_tendon.sysid.compare import compare_prediction
    from legged_tendon.sysid.newton.backend import NewtonBackend, ShootingConfig
    from legged_tendon.sysid.newton.candidates import describe
    from legged_tendon.sysid.report import select_window

    try:
        cfg = ShootingConfig(k=args.k, task=args.task, control_type=args.control_type,
                             command_timing=args.command_timing, device=args.device)
        runs = [select_window(read_log(p, validate=False), args.start, args.end, p) for p in args.log]  # checked
        log, note = concat_logs(runs, list(args.log))  # several runs: one after another, the step a gap
        if note:
            print(f"warning: {note}", file=sys.stderr)
        params = load_actuator_params(args.params) if args.params else None
        backend = NewtonBackend(args.candidate or [{}], cfg, params)
        res = backend.result(log, source=" + ".join(args.log))
    except (LogError, ActuatorParamsError, ConfigError, FileNotFoundError, ValueError) as exc:
        return _err(str(exc))
    best = int(res.cost("train").argmin())
    joints = compare_prediction(res.prediction(best, "joints"))
    base = compare_prediction(res.prediction(best, "base"))
    W = res.window_starts.size
    C = res.num_candidates
    print(f"whole-robot replay in Newton: k={res.k} samples ({res.k / log.rate_hz:.3g} s) per window, {W} windows x "
          f"{C} candidate(s) = {W * C} worlds; {res.control_type} mode, command timing {res.command_timing}, "
          f"{res.substeps} physics substeps per sample; replay {res.wall_s:.2f} s")
    print(f"candidate: {describe(res.candidates[best])}" + (" (lowest training cost)" if C > 1 else ""))
    print(joints.format_text(per_joint=args.per_joint))
    print("base (columns x, y, z; base_rpy = roll, pitch, yaw)")
    print(base.format_text(per_joint=args.per_joint))
    scores = res.scores()
    if C > 1:
        print(scores.format_text())
    if args.json:
        Path(args.json).write_text(json.dumps({
            "k": res.k, "joints": joints.rows, "base": base.rows, "candidates": res.candidates,
            "train_cost": scores.train_cost.tolist(), "held_cost": scores.held_cost.tolist(), "selected": best},
            indent=1, default=float))
    return 0
