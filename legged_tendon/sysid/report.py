"""One command, one report: compare -> diagnose -> add -> refit -> export, as HTML with PNG plots.

``run_report`` reads the log and the parameter file, runs :func:`.workflow.run_loop`, writes the
fitted parameters into a copy of ``actuators.toml`` (``actuators_fitted.toml``) with the suggested
domain-randomisation ranges (``dr_ranges.toml``), and writes ``index.html`` plus its figures into the
output folder. Progress goes to the ``progress`` callable (the CLI prints it on stderr).
"""

from __future__ import annotations

import html
import json
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from legged_tendon.actuator.spec import effects_from_params
from legged_tendon.assets.actuator_params import ActuatorParams, load_actuator_params
from legged_tendon.assets.robot_params import robot_dir
from legged_tendon.measurements import Log, LogError, LogWarning, read_log
from legged_tendon.measurements._files import check_input, read_map_file
from legged_tendon.measurements.clean import clean_log
from legged_tendon.measurements.column_map import ColumnMap, load_column_map, read_mapped_csv
from legged_tendon.measurements.concat import concat_logs
from legged_tendon.measurements.validate import drop_unknown_channels
from legged_tendon.sysid import plots
from legged_tendon.sysid.compare import CompareResult
from legged_tendon.sysid.data import ReplayConfig
from legged_tendon.sysid.diagnose import NOT_SIGNIFICANT, Diagnosis, candidate_cells
from legged_tendon.sysid.export import dr_ranges, export_params, report_id, write_dr_ranges
from legged_tendon.sysid.one_side import require_logged
from legged_tendon.sysid.replay import ActuatorBackend
from legged_tendon.sysid.workflow import LoopResult, run_loop, trusted_instances
from legged_tendon.utils.provenance import provenance

CSS = """body{font-family:sans-serif;max-width:1000px;margin:2em auto;color:#222;font-size:14px}
table{border-collapse:collapse;margin:.6em 0}td,th{border:1px solid #ccc;padding:2px 7px;font-size:12px;text-align:right}
th{background:#eee}td.l,th.l{text-align:left}h2{border-bottom:2px solid #446;margin-top:1.6em}
.ok{color:#161}.bad{color:#a11}img{max-width:100%;border:1px solid #ddd;margin:.3em 0}.small{color:#666;font-size:12px}"""


@dataclass
class ReportResult:
    """What ``run_report`` produced."""

    index: Path
    loop: LoopResult
    params_out: Path | None
    dr_out: Path | None
    figures: list[Path]
    seconds: float


def load_params(robot: str, params_path: str | Path | None) -> ActuatorParams:
    """The parameter file given, or the robot's ``resources/robots/<robot>/actuators.toml``."""
    path = Path(params_path) if params_path else robot_dir(robot) / "actuators.toml"
    if not params_path and not robot_dir(robot).is_dir():
        raise FileNotFoundError(f"unknown robot {robot!r}: no folder {robot_dir(robot)}")
    return load_actuator_params(path)


def load_topic_map(path: str | Path) -> tuple[dict, list[str] | None]:
    """(topic map, joint names or None) from a JSON or TOML file: ``{"channels": {<channel>: {"topic", "field",
    ...}}, "joint_names": [...]}`` (see ``measurements.io_mcap``); a file without "channels" is the topic map
    itself. LogError names the file and the problem."""
    p = Path(path)
    doc = read_map_file(p, "topic map")
    channels = doc.get("channels", doc)
    names = doc.get("joint_names")
    if names is not None and (not isinstance(names, list) or not all(isinstance(n, str) for n in names)):
        raise LogError(f"{p}: joint_names must be a list of joint names")
    return {k: v for k, v in channels.items() if k != "joint_names"}, names


def select_window(log: Log, start: float | None, end: float | None, source: str = "") -> Log:
    """The samples from ``start`` to ``end`` s after the log's first sample (None: its start / end); LogError
    (one line, naming the option) for a window outside the log or an empty one."""
    if start is None and end is None:
        return log
    src = source or str(log.meta.get("source", "log"))
    t = log.channels["time"]
    span = float(t[-1] - t[0])
    for name, v in (("--start", start), ("--end", end)):
        if v is not None and not (np.isfinite(v) and v >= 0):
            raise LogError(f"{src}: {name} {v}: expected seconds >= 0 from the log's first sample")
    if start is not None and start >= span:
        raise LogError(f"{src}: --start {start:g} s is at or past the log's end ({span:.6g} s after its first sample)")
    if start is not None and end is not None and end <= start:
        raise LogError(f"{src}: --end {end:g} s must be after --start {start:g} s")
    t0 = float(t[0])
    return log.slice(None if start is None else t0 + start, None if end is None else t0 + end)


def read_replay_log(path: str | Path | Sequence[str | Path], topic_map: str | Path | None = None,
                    start: float | None = None, end: float | None = None,
                    column_map: str | Path | None = None) -> Log:
    """Read a log for the actuator-domain replay (LogError with a one-line reason); an .mcap file needs a
    ``topic_map`` file (see :func:`load_topic_map`), whose ``joint_names`` replace the log's. NaN/inf
    samples and repeated samples are kept as they are (``measurements.dropouts``, ``measurements.repeats``:
    the replay fills the first and leaves both out). ``start`` / ``end``: the window of the log
    to use, s after its first sample (:func:`select_window`). ``column_map``: a CSV in the robot's own
    column names, read through that map (``measurements.column_map``; no sidecar). Several paths: each run
    is read and windowed so, then the runs are joined into one log (``measurements.concat``; channels not in
    every run are left out with a ``LogWarning``)."""
    paths = [path] if isinstance(path, (str, Path)) else list(path)
    cmap = None
    if column_map is not None:
        if topic_map is not None:
            raise LogError(f"{column_map}: a column map (CSV) and a topic map (MCAP) cannot both be given")
        cmap = load_column_map(column_map)
    logs = [_read_one(p, topic_map, start, end, cmap) for p in paths]
    log, note = concat_logs(logs, [str(p) for p in paths])
    if note:
        warnings.warn(note, LogWarning, stacklevel=2)
    return log


def _read_one(path: str | Path, topic_map: str | Path | None, start: float | None, end: float | None,
              cmap: ColumnMap | None = None) -> Log:
    if cmap is not None:
        if Path(path).suffix.lower() != ".csv":
            raise LogError(f"{path}: a column map applies to .csv files (an MCAP log takes --topic-map)")
        check_input(Path(path))
        log = read_mapped_csv(path, cmap)
    elif topic_map is None:
        if Path(path).suffix == ".mcap":
            raise LogError(f"{path}: an MCAP log needs a topic map (--topic-map FILE: channel -> topic/field, "
                           "see docs/log_schema.md)")
        log = read_log(path, validate=False)
    else:
        tmap, names = load_topic_map(topic_map)
        log = read_log(path, topic_map=tmap, validate=False)
        if names is not None:
            if len(names) != log.num_joints:
                raise LogError(f"{topic_map}: {len(names)} joint_names for a log of {log.num_joints} joints")
            log = Log(log.channels, {**log.meta, "joint_names": list(names)})
    log, unknown = drop_unknown_channels(log)
    if unknown:
        warnings.warn(f"{path}: ignoring {len(unknown)} column(s) that are not schema channels: "
                      f"{', '.join(unknown[:6])}{' ...' if len(unknown) > 6 else ''} (name your own columns x_..., "
                      "or read a robot's own names with --column-map)", LogWarning, stacklevel=3)
    log = select_window(log, start, end, str(path))
    # NaN/inf samples (dropouts), repeated samples (a logger that wrote one twice), spikes and wrapped
    # encoders are allowed: the replay makes them good and leaves them out (measurements.clean, sysid.data.prepare)
    require_logged(clean_log(log, str(path)).log, str(path))
    return log


def _t(rows: list[list], head: list[str], left: int = 1) -> str:
    h = "".join(f"<th class='l'>{html.escape(x)}</th>" if i < left else f"<th>{html.escape(x)}</th>"
                for i, x in enumerate(head))
    body = ""
    for r in rows:
        body += "<tr>" + "".join(f"<td class='l'>{x}</td>" if i < left else f"<td>{x}</td>" for i, x in enumerate(r)) + "</tr>"
    return f"<table><tr>{h}</tr>{body}</table>"


def _f(x: float, fmt: str = ".1f") -> str:
    return "-" if x is None or not np.isfinite(x) else format(x, fmt)


def _compare_rows(before: CompareResult, after: CompareResult) -> list[list]:
    rows = []
    for r in before.channel_table():
        if r["split"] != "held":
            continue
        ch = r["channel"]
        tr0 = before.fit(ch, split="train")
        tr1, he1 = after.fit(ch, split="train"), after.fit(ch, split="held")
        rms1 = next(x["rms"] for x in after.channel_table() if x["channel"] == ch and x["split"] == "held")
        unit = before.prediction.units.get(ch, "")
        rows.append([ch, _f(tr0), _f(r["fit"]), f"{r['rms']:.3g} {unit}", _f(tr1), _f(he1), f"{rms1:.3g} {unit}"])
    return rows


def _phase_rows(res: CompareResult) -> list[list]:
    phases = sorted({r["phase"] for r in res.rows if r["phase"] != "all"})
    if not phases:
        return []
    rows = []
    for ch in res.prediction.measured:
        rows.append([ch] + [_f(res.fit(ch, phase=p)) if any(r["phase"] == p and r["channel"] == ch and r["split"] == "held"
                                                          and r["joint"] == "all" for r in res.rows) else "-" for p in phases])
    return [["phase"] + phases] + rows


def _diag_html(diag: Diagnosis, k: int, out: Path, figs: list[Path], top: int = 10) -> str:
    rows = []
    for i, c in enumerate(diag.candidates[:top]):
        th = c.theta if c.theta is not None else c.theta0
        par = ", ".join(f"{n}={v:.4g}" for n, v in c.effect.to_dict(th).items()) if th is not None else ""
        sig = "<span class='ok'>yes</span>" if c.significant else "no"
        removed, score = candidate_cells(c)  # the text table's cells: "n.s." / "not fitted" without a quick fit
        rows.append([f"{i + 1}. {html.escape(c.label)}", sig, f"{c.stat:.1f}", f"{c.p_adjusted:.2g}",
                     html.escape(removed), html.escape(score), html.escape(par)])
    s = _t(rows, ["effect@joint", "significant", "test statistic", "p (Holm)", "residual removed", "score",
                  "quick-fit parameters"])
    s += (f"<p class='small'>{len(diag.significant)} of {len(diag.candidates)} (effect, joint) tests significant at "
          f"family-wise alpha = {diag.alpha:g}; score = fitted reduction of the weighted RSS - p ln N "
          f"(N = {diag.n_residuals}); {NOT_SIGNIFICANT}: not significant (not fitted).</p>")
    fr = out / f"ranking_{k}.png"
    figs.append(plots.ranking(diag, fr))
    s += f"<img src='{fr.name}'>"
    for i, c in enumerate(diag.candidates[:3]):
        if c.evidence is None:
            continue
        fp = out / f"evidence_{k}_{i + 1}.png"
        figs.append(plots.evidence(c.evidence, fp, title=f"{c.label}: {c.evidence.statistic}"))
        s += f"<p><b>{i + 1}. {html.escape(c.label)}</b>: {html.escape(c.evidence.text)}</p><img src='{fp.name}'>"
    alarm = diag.alarm_text()  # the statistic that triggered it, as in the text output
    if alarm:
        s += f"<p class='bad'>Alarm: {html.escape(alarm)} - something is still missing.</p>"
    else:
        s += "<p class='ok'>No alarm: every residual column is white (Ljung-Box) and uncorrelated with the inputs.</p>"
    return s


def _worst_column(res: CompareResult) -> tuple[str, int]:
    worst, key = None, None
    names = list(res.prediction.joint_names)
    for r in res.rows:
        if r["split"] == "held" and r["phase"] == "all" and r["joint"] != "all":
            # residual relative to the channel's own best column
            v = r["rms"]
            ch_rms = [x["rms"] for x in res.rows if x["channel"] == r["channel"] and x["split"] == "held"
                      and x["phase"] == "all" and x["joint"] != "all"]
            rel = v / max(np.median(ch_rms), 1e-300)
            if worst is None or rel > worst:
                worst, key = rel, (r["channel"], names.index(r["joint"]))
    return key


def run_report(log_path: str | Path | Sequence[str | Path], robot: str, out_dir: str | Path, *,
               params_path: str | Path | None = None, config: ReplayConfig | None = None, max_effects: int | None = None, alpha: float = 0.01,
               progress: Callable[[str], None] | None = None, overwrite: bool = False, strategy: str = "single",
               topic_map: str | Path | None = None, window: tuple[float | None, float | None] = (None, None),
               column_map: str | Path | None = None) -> ReportResult:
    """Run the whole loop on a log and write the report; see the module doc."""
    t_start = time.perf_counter()
    config = config or ReplayConfig()
    say = (lambda s: progress(f"[{time.perf_counter() - t_start:6.1f} s] {s}")) if progress else (lambda s: None)
    out = Path(out_dir)
    if out.exists() and any(out.iterdir()) and not overwrite:
        raise FileExistsError(f"output folder {out} is not empty (pass --overwrite to reuse it)")
    out.mkdir(parents=True, exist_ok=True)
    log = read_replay_log(log_path, topic_map, *window, column_map=column_map)
    if not isinstance(log_path, (str, Path)):  # several runs joined: named together
        log_path = " + ".join(str(p) for p in log_path)
    say(f"read {log_path}")
    params = load_params(robot, params_path)
    if log.meta.get("robot") != robot:
        say(f"note: log robot {log.meta.get('robot')!r} differs from --robot {robot!r}")
    base = effects_from_params(params, log.joint_names)
    say(f"{log.num_samples} samples at {log.rate_hz:g} Hz, {log.num_joints} joints; "
        f"{len(base)} effect(s) already in the parameter file")
    model = ActuatorBackend(params, base, config).model(log, source=str(log_path))
    for w in model.data.warnings:
        say(f"warning: {w}")
    say("comparing the model with the measurements")
    loop = run_loop(model, max_rounds=max_effects, alpha=alpha, progress=say, strategy=strategy)
    rid = report_id()
    figs: list[Path] = []
    params_out = dr_out = None
    trusted, trust_notes = trusted_instances(loop.fit, log.joint_names)
    labels = {i.label(log.joint_names) for i in trusted}
    estimates = [e for e in (loop.fit.estimates if loop.fit else []) if e.label in labels]
    if trusted:
        say("exporting fitted parameters")
        params_out, _ = export_params(params, trusted, estimates, log.joint_names,
                                      out / "actuators_fitted.toml", rid=rid, overwrite=True)
        dr_out = write_dr_ranges(dr_ranges(estimates), out / "dr_ranges.toml", rid)
    for k, f in enumerate(loop.analysis.findings[:4] if loop.analysis else []):
        if f.plot.get("x") is not None:
            figs.append(plots.evidence_curve(f, out / f"unexplained_{k}.png"))
    say("writing figures")
    dt = 1.0 / log.rate_hz
    p0, p1 = loop.initial.prediction, loop.final.prediction
    ch, j = _worst_column(loop.initial)
    span = min(2.0, 0.5 * log.duration)
    t0 = _busy_window(p0, ch, j, dt, span)
    figs.append(plots.timeseries(p0, ch, j, out / "compare_nominal.png", t0, span, dt,
                                 title=f"nominal model: {ch}[{p0.joint_names[j]}] (held-out fit {loop.initial.fit(ch, p0.joint_names[j]):.1f} %)"))
    figs.append(plots.timeseries(p0, ch, j, out / "compare_final.png", t0, span, dt,
                                 title=f"{ch}[{p0.joint_names[j]}]: nominal vs fitted model", other=p1,
                                 other_label="fitted model"))
    for c in p0.measured:
        figs.append(plots.fit_bars([("nominal", loop.initial), ("fitted", loop.final)], c, out / f"fit_{c}.png"))
    figs.append(plots.waterfall(loop.ladder, out / "waterfall.png"))
    say("writing index.html")
    index = out / "index.html"
    index.write_text(_html(log_path, log, robot, params, loop, rid, figs, out, params_out, dr_out, estimates, config,
                           trust_notes, model.data.warnings))
    secs = time.perf_counter() - t_start
    say(f"done: {index}")
    return ReportResult(index, loop, params_out, dr_out, figs, secs)


def _busy_window(pred, ch: str, j: int, dt: float, span: float) -> float:
    """Start time of the window with the largest residual energy (2 s windows)."""
    r = (pred.measured[ch][:, j] - pred.predicted[ch][:, j]) ** 2
    n = max(1, int(span / dt))
    c = np.convolve(r, np.ones(n), mode="valid")
    return float(np.argmax(c) * dt) if c.size else 0.0


def _html(log_path, log: Log, robot: str, params: ActuatorParams, loop: LoopResult, rid: str, figs, out: Path,
          params_out, dr_out, estimates, config: ReplayConfig, trust_notes: list[str] = (),
          data_notes: Sequence[str] = ()) -> str:
    e = html.escape
    s = [(f"<!doctype html><html><head><meta charset='utf-8'><title>legged_tendon workbench report {rid}</title>"
          f"<style>{CSS}</style></head><body>")]
    s.append(f"<h1>Model-validation report</h1><p class='small'>{rid} &middot; log <code>{e(str(log_path))}</code> "
             f"&middot; robot <b>{e(robot)}</b> &middot; parameters <code>{e(str(params.path))}</code></p>")
    v = loop.verdict
    cls = {"done": "ok", "unexplained": "bad", "ambiguous": "bad", "limit": "bad"}.get(v.status, "")
    fit0 = loop.initial.fit_all("held") if hasattr(loop.initial, "fit_all") else None
    s.append(f"<h2>Verdict: <span class='{cls}'>{e(v.status)}</span></h2><p>{e(v.text)}</p>")
    s.append(f"<p>{loop.rounds} round(s) of the loop ({e(loop.stop_reason)}; limit "
             f"{loop.max_rounds if loop.max_rounds else 'none: until nothing is significant'}), {loop.wall_s:.1f} s. "
             + (f"Held-out RMS (noise units): {loop.ladder[0].held_rms:.4g} (start) -> "
                f"{[st for st in loop.ladder if st.accepted][-1].held_rms:.4g} (final)." if loop.ladder else "")
             + "</p>")
    links = [f"<a href='{e(p.name)}'>{e(p.name)}</a>" for p in (params_out, dr_out) if p is not None]
    if links:
        s.append("<p>Exported: " + ", ".join(links) + (f". {e('; '.join(trust_notes))}." if trust_notes else "") + "</p>")
    if data_notes:  # what the replay did to the log (filled samples, a derived transmission side, units)
        s.append("<h2>Notes on the log</h2><ul>" + "".join(f"<li>{e(n)}</li>" for n in data_notes) + "</ul>")
    if loop.analysis is not None and loop.analysis.findings:
        s.append("<h3>What the residuals still depend on</h3><ul>"
                 + "".join(f"<li>{e(f.text)}</li>" for f in loop.analysis.findings[:8]) + "</ul>")
        for k, f in enumerate(loop.analysis.findings[:4]):
            if (out / f"unexplained_{k}.png").exists():
                s.append(f"<img src='unexplained_{k}.png' alt='{e(f.text)}'>")
    del fit0
    s.append(f"<p>{log.num_samples} samples at {log.rate_hz:g} Hz ({log.duration:.2f} s), {log.num_joints} joints, "
             f"source: {e(str(log.meta.get('source', '?')))}. Replay: velocity {config.velocity}, encoder convention "
             f"{e(loop.model.data.inputs.elastic)}, sensor delay {loop.model.data.delay_samples} sample(s), split "
             f"{config.block_s:g} s blocks with {100 * config.holdout_fraction:.0f} % held out.</p>")
    s.append("<h2>1. Compare</h2><p>Fit % = 100 (1 - ||y - yhat|| / ||y - mean y||), all joints stacked.</p>")
    s.append(_t(_compare_rows(loop.initial, loop.final),
                ["channel", "nominal: train", "nominal: held-out", "held-out RMS", "fitted: train", "fitted: held-out",
                 "held-out RMS"]))
    pr = _phase_rows(loop.initial)
    if pr:
        s.append("<p>Held-out fit % per phase (nominal model):</p>" + _t(pr[1:], pr[0]))
    for c in loop.initial.checks:
        s.append(f"<p class='small'>Check: the clip bound {c['name']} recomputed from the logged states matches the "
                 f"logged one with fit {c['fit']:.2f} % (max |difference| {c['max_abs_diff']:.3g} N*m).</p>")
    s.append("<img src='compare_nominal.png' alt='measured and predicted (nominal model) time series of the worst column'>")
    for c in loop.initial.prediction.measured:
        s.append(f"<img src='fit_{c}.png' alt='held-out fit % of {c} per joint, nominal and fitted model'>")
    for k, it in enumerate(loop.iterations):
        s.append(f"<h2>2.{k + 1} Diagnose (round {k + 1})</h2>")
        s.append(_diag_html(it.diagnosis, k + 1, out, figs))
        for st in it.tried:
            verdict = "<span class='ok'>accepted</span>" if st.accepted else "<span class='bad'>rejected</span>"
            s.append(f"<h3>Add and refit: {e(st.label)} ({verdict})</h3>")
            if st.fit is not None:
                rows = [[e(x.name), f"{x.value:.5g}", e(x.unit), f"[{x.ci[0]:.5g}, {x.ci[1]:.5g}]", e(x.ci_method),
                         "yes" if x.at_bound else ""] for x in st.fit.estimates]
                s.append(f"<p class='small'>{e(st.fit.method)}, {st.fit.nfev} model evaluations, condition number "
                         f"{st.fit.condition:.3g}</p>")
                s.append(_t(rows, ["parameter", "estimate", "unit", "95 % interval", "interval", "at bound"]))
                for w in st.fit.warnings:
                    s.append(f"<p class='bad small'>warning: {e(w)}</p>")
    s.append(f"<h2>3. Model ladder</h2><p>Stop: {e(loop.stop_reason)}. An effect is accepted only if the held-out "
             "weighted RSS falls by more than 2 per added parameter.</p>")
    chans = list(loop.initial.prediction.measured)
    rows = []
    for st in loop.ladder:
        rows.append([e(st.label), "yes" if st.accepted else "no", str(st.k), f"{st.held_rms:.4g}"] +
                    [_f(st.fit_held[c]) for c in chans] + [_f(st.d_aic, ".0f"), _f(st.d_bic, ".0f")])
    s.append(_t(rows, ["model", "accepted", "parameters", "held-out RMS (noise units)"] +
                [f"fit % {c} (held-out)" for c in chans] + ["dAIC", "dBIC"]))
    s.append("<img src='waterfall.png' alt='held-out RMS of every model of the ladder'>"
             "<img src='compare_final.png' alt='the worst column: nominal and fitted model against the measurement'>")
    s.append("<h2>4. Export</h2>")
    if params_out:
        s.append(f"<p>Fitted parameters written to <a href='{e(params_out.name)}'><code>{e(params_out.name)}</code></a> (a copy of "
                 f"<code>{e(str(params.path))}</code>; effects in its <code>[[effects]]</code> tables, provenance "
                 f"<code>fitted: {rid}, 95% CI [...]</code>). Suggested domain-randomisation ranges "
                 f"(value -+ 2 x CI half-width, within the physical bounds) in <code>{e(dr_out.name)}</code>:</p>")
        rows = [[e(r["name"]), f"{r['value']:.5g}", f"[{r['low']:.5g}, {r['high']:.5g}]", e(r["unit"])]
                for r in dr_ranges(estimates)]
        s.append(_t(rows, ["parameter", "estimate", "DR range", "unit"]))
    else:
        s.append("<p>No effect was added: nothing to export.</p>")
    hidden = log.meta.get("hidden_effect")
    if isinstance(hidden, dict) and hidden.get("effects") is not None:
        s.append("<h2>Appendix: the hidden effect of this generated log</h2>")
        if not hidden["effects"]:
            s.append("<p>The log was generated without a hidden effect.</p>")
        for h in hidden["effects"]:
            rows = []
            label = f"{h['name']}@{h['joint']}"
            for pn, v in h["params"].items():
                est = next((x for x in estimates if x.label == label and x.param == pn), None)
                inside = "" if est is None else ("<span class='ok'>yes</span>" if est.contains(v) else
                                                 "<span class='bad'>no</span>")
                rows.append([e(f"{label}.{pn}"), f"{v:.5g}", "-" if est is None else f"{est.value:.5g}",
                             "-" if est is None else f"[{est.ci[0]:.5g}, {est.ci[1]:.5g}]", inside])
            s.append(_t(rows, ["parameter", "true", "fitted", "95 % interval", "true inside"]))
    prov = provenance()
    commit = prov["git_commit"] or "installed package"
    s.append("<p class='small'>legged_tendon model-validation workbench (legged_tendon.sysid). "
             f"Command: <code>{e(prov['command'])}</code>; code {e(commit)}"
             f"{' (with uncommitted changes)' if prov['git_dirty'] else ''}; {e(prov['hardware'])}; "
             + e(", ".join(f"{k} {v}" for k, v in prov["packages"].items())) + f"; {e(prov['date'])}.</p></body></html>")
    return "\n".join(s)


def summary_json(res: ReportResult) -> str:
    """A machine-readable summary of a report (ladder, accepted effects, estimates)."""
    loop = res.loop
    last = [s for s in loop.accepted if s.fit is not None]
    est = last[-1].fit.estimates if last else []
    return json.dumps({
        "index": str(res.index), "stop_reason": loop.stop_reason,
        "ladder": [{"label": s.label, "accepted": s.accepted, "k": s.k, "held_rms": s.held_rms,
                    "fit_held": s.fit_held, "d_aic": s.d_aic, "d_bic": s.d_bic} for s in loop.ladder],
        "estimates": [{"name": x.name, "value": x.value, "ci": list(x.ci), "unit": x.unit} for x in est],
    }, indent=1, default=float)
