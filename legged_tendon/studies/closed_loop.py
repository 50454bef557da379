"""Close the loop: identify the plant from a policy's rollout, retrain on the identified model, and
measure the model-to-plant gap before and after.

    (a) roll the trained policy out on the plant (``rl.play.evaluate`` with the plant's actuator file) and
        write the measurement log (:func:`plant_log`)
    (b) identify the plant with the workbench's actuator-domain replay (``sysid.workflow.run_loop``,
        strategy "grouped")
    (c) export the fitted model into a copy of the training model's actuator file (``sysid.export``; a
        parameter fitted at a physical bound other than its null is not identified and is written at its
        null, see ``sysid.workflow.trusted_instances``) and retrain on it (``actuator.file`` = that file):
        warm start from the checkpoint (optimizer and iteration counter too), ``iterations`` more PPO
        iterations; a *control* run gets the same extra iterations on the unchanged training model, so
        that "more training" and "a better model" can be told apart
    (d) evaluate every policy on its training model and on the plant: the gap is plant - model of each
        jump metric

The plant, the training model and the identified model are all actuator files: the simulator runs the
effects of whichever file it is given, with no table in between.

How the rollout becomes a measurement log (what the actuator-domain replay needs):

* **Controller view.** The chain's buffers (tau_cmd, tau_m, tau_j, m_pos, m_vel, the bound) are those
  of the control step's last physics substep, computed from the state at the *start* of that
  substep, while the logged q, qd are the state after it. The log therefore carries the state the
  chain saw: qd = A^-T m_vel (exact) and q = q_after - physics_dt qd_after (exact for MuJoCo's
  semi-implicit ``implicitfast`` step, q' = q + dt qd').
* **Discontinuities.** The first sample of every env and the two samples at every reset (the
  channels mix the old and the new episode; the chain's memory is reset) are flagged in the extra
  channel ``x_replay_invalid`` and left out of the comparison.
* **The controller's bound.** The replay uses the logged ``tau_m_bound`` (what the controller clipped
  with).
* **Sensors.** A rollout is noise-free (float32); the log gets the workbench's sensor pipeline
  (``sysid.sensors``: encoder noise and quantisation, current-sensor ADC, joint-torque noise) on q,
  m_pos, tau_m and tau_j. Velocities stay the simulator's and the replay uses them
  (``velocity="logged"``).
* **Delay.** The plant's ``delay`` effect acts on the motor command (tau_cmd -> tau_m), which the
  log holds on both sides, so the actuator-domain replay identifies it like any other effect.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from legged_tendon.actuator.effects import get_effect
from legged_tendon.actuator.spec import ActuatorSpec
from legged_tendon.assets.actuator_params import ActuatorParams
from legged_tendon.envs.base.config import resolve
from legged_tendon.envs.base.setup import RobotSetup
from legged_tendon.envs.registry import get_task
from legged_tendon.kernels.transmission_ref import motor_to_joint_pos
from legged_tendon.measurements import CTRL_Q, CTRL_QD, REPLAY_INVALID, Log, make_meta, write_log
from legged_tendon.rl.play import eval_overrides, evaluate
from legged_tendon.rl.rollout import Rollout
from legged_tendon.rl.runs import find_checkpoint
from legged_tendon.rl.train import train_task
from legged_tendon.sysid.data import ReplayConfig, ReplayData, prepare
from legged_tendon.sysid.export import export_params
from legged_tendon.sysid.refit import FitResult
from legged_tendon.sysid.replay import ActuatorBackend
from legged_tendon.sysid.sensors import NoiseDraws, SensorConfig, measure
from legged_tendon.sysid.workflow import LoopResult, run_loop, trusted_instances

INVALID = REPLAY_INVALID
# channels copied from the rollout unchanged (commands, the controller's own numbers, base states)
PASS_THROUGH = ("m_target", "q_target", "tau_cmd", "tau_j_safe", "tau_m_bound", "actions", "base_pos", "base_quat",
                "base_lin_vel", "base_ang_vel", "foot_force", "contact", "x_foot_z", "x_tau_m_enc")


# ---------------------------------------------------------------------------------------- (a) the log
def plant_log(rollout: Rollout, params: ActuatorParams, joint_names: Sequence[str], physics_dt: float,
              env_ids: Sequence[int], *, robot: str, elastic: str, sensors: SensorConfig | None = None,
              seed: int = 0, **meta: Any) -> Log:
    """The measurement log of a plant rollout in the controller's view (see the module doc).

    Args:
        rollout: an ``rl.rollout.Rollout`` of a coupled-chain env.
        params: the env's actuator parameters (``env.actuator_params``).
        joint_names: the D joint names.
        physics_dt: physics substep, s (``env.physics_dt``).
        env_ids: envs to log; their records are concatenated in time (each start flagged invalid).
        robot, elastic: robot name and the env's encoder convention (``cfg.actuator.elastic``).
        sensors: sensor pipeline for q, m_pos, tau_m, tau_j (None: the exact simulated values); its
            delay must round to 0 samples.
        seed: noise seed.
        **meta: extra metadata (task, policy ...).

    Raises:
        ValueError: unknown env index, bad substep, or a sensor delay of one sample or more.
    """
    c = rollout.channels
    T, N = rollout.done.shape
    dt = float(rollout.dt)
    if not 0 < physics_dt <= dt:
        raise ValueError(f"physics_dt: expected 0 < physics_dt <= {dt} s (the control period), got {physics_dt}")
    ids = [int(e) for e in env_ids]
    if not ids or any(not 0 <= e < N for e in ids):
        raise ValueError(f"env_ids: expected indices in [0, {N}), got {list(env_ids)}")
    if sensors is not None and round(sensors.delay_s / dt) != 0:
        raise ValueError(f"sensors.delay_s = {sensors.delay_s} s is a whole sample at {1 / dt:g} Hz; use 0")
    A = params.torque_map()
    D = len(joint_names)
    L = D // params.joints_per_leg
    peak = np.tile(params.peak_torque, L)
    rng = np.random.default_rng(seed)
    segs = []
    for e in ids:
        g = lambda k, e=e: np.asarray(c[k][:, e], dtype=np.float64)
        # the state the chain read (recorded by rl.rollout; older rollouts: reconstructed from the state after)
        qd = g(CTRL_QD) if CTRL_QD in c else motor_to_joint_pos(g("m_vel"), A, L)
        q = g(CTRL_Q) if CTRL_Q in c else g("q") - physics_dt * g("qd")
        ch = {"q": q, "qd": qd, "m_pos": g("m_pos"), "m_vel": g("m_vel"), "tau_m": g("tau_m"), "tau_j": g("tau_j")}
        if sensors is not None:
            meas = measure(sensors, dt, q, ch["m_pos"], ch["tau_m"], ch["tau_j"], peak, NoiseDraws.draw(rng, (T, D)),
                           qd[0], ch["m_vel"][0])
            ch.update({k: meas[k] for k in ("q", "m_pos", "tau_m", "tau_j")})
        ch.update({k: g(k) for k in PASS_THROUGH if k in c})
        bad = np.zeros(T)
        bad[0] = 1.0
        for t in np.flatnonzero(rollout.done[:, e]):
            bad[t:t + 2] = 1.0
        ch[INVALID] = bad
        segs.append(ch)
    chans = {k: np.concatenate([s[k] for s in segs]) for k in segs[0]}
    chans["time"] = np.arange(len(ids) * T) * dt
    extra = {"sensor_pipeline": sensors.meta(dt, peak)} if sensors is not None else {}
    notes = ("plant rollout in the controller's view (legged_tendon.studies.closed_loop): q, qd are the state the "
             f"chain saw at the last substep; envs {ids} concatenated; {INVALID} flags starts and resets")
    md = make_meta(robot, 1.0 / dt, list(joint_names), source="play", conventions={"tendon_stretch": elastic},
                   notes=notes, **extra, **meta)
    return Log(chans, md)


def replay_data(log: Log, params: ActuatorParams) -> ReplayData:
    """The log prepared for the actuator-domain replay: logged velocities, the log's encoder
    convention, samples flagged in ``x_replay_invalid`` left out, and the logged controller bound
    (``tau_m_bound``) used for the clip instead of the recomputed one."""
    data = prepare(log, params, ReplayConfig(velocity="logged"))
    inputs = data.inputs
    if "tau_m_bound" in log:
        inputs = inputs.with_signals(bound=np.ascontiguousarray(log["tau_m_bound"]))
    return replace(data, inputs=inputs)


# ---------------------------------------------------------------------------------------- (b) identify
def identify(data: ReplayData, *, max_rounds: int = 6, alpha: float = 0.01, tries: int = 2,
             progress: Callable[[str], None] | None = None) -> LoopResult:
    """The workbench's loop, grouped (one effect on every significant joint per round), on a prepared log."""
    model = ActuatorBackend(data.params, (), data.config).model(data)
    return run_loop(model, strategy="grouped", max_rounds=max_rounds, tries=tries, alpha=alpha, progress=progress)


def truth_of(plant: ActuatorParams, joint_names: Sequence[str]) -> list[dict]:
    """The plant's effects as {name, joint, params} (what the identification is compared with)."""
    spec = ActuatorSpec.build(plant, num_legs=len(joint_names) // plant.joints_per_leg, joint_names=joint_names)
    return [{"name": i.name, "joint": joint_names[i.joint], "params": i.effect.to_dict(i.theta)} for i in spec.effects]


# ---------------------------------------------------------------------------------------- truth vs fit
def compare_with_truth(fit: FitResult | None, truth: Sequence[Mapping[str, Any]], joint_names: Sequence[str]
                       ) -> tuple[list[dict], list[str]]:
    """Rows (one per fitted parameter) with the plant's true value and whether the 95 % interval
    holds it, and the labels of true effects the fit does not contain.

    The true value of a parameter of an effect the plant does not have is its null (the effect is
    absent); a Stribeck fit on a joint with Coulomb + viscous friction is compared on F_c and b
    (dF: null 0; v_s: none)."""
    by = {(t["name"], t["joint"]): t["params"] for t in truth}
    rows = []
    found = set()
    for e in (fit.estimates if fit is not None else []):
        name, joint = e.label.split("@", 1)
        eff = get_effect(name)
        p = next(p for p in eff.params if p.name == e.param)
        tp = by.get((name, joint))
        if tp is None and name == "stribeck":
            tp = by.get(("coulomb_viscous", joint))
            if tp is not None:
                found.add(("coulomb_viscous", joint))
        elif tp is not None:
            found.add((name, joint))
        true = tp.get(e.param) if tp is not None else None
        if true is None and not p.nuisance:
            true = p.null
        rows.append({"label": e.label, "param": e.param, "unit": e.unit, "value": e.value, "ci": list(e.ci),
                     "truth": true, "inside": None if true is None else bool(e.ci[0] <= true <= e.ci[1])})
    missed = [f"{t['name']}@{t['joint']}" for t in truth
              if t["joint"] in joint_names and (t["name"], t["joint"]) not in found]
    return rows, missed


# ---------------------------------------------------------------------------------------- the loop
@dataclass(frozen=True)
class LoopConfig:
    """Budget and settings of :func:`close_loop`.

    Attributes:
        iterations: PPO iterations of the retraining (warm start) and of the control run.
        num_envs: training envs.
        eval_envs, eval_seconds: evaluation of every policy on model and plant.
        id_envs, id_seconds: the identification rollout (envs concatenated into one log).
        max_rounds, alpha: identification (see :func:`identify`).
        control: also fine-tune on the unchanged training model (the control arm).
        sensors: sensor pipeline of the identification log.
        device: torch / Warp device.
    """

    iterations: int = 300
    num_envs: int = 4096
    eval_envs: int = 64
    eval_seconds: float = 10.0
    id_envs: int = 4
    id_seconds: float = 10.0
    max_rounds: int = 6
    alpha: float = 0.01
    control: bool = True
    sensors: SensorConfig = field(default_factory=lambda: SensorConfig(delay_s=0.0))
    device: str = "cuda:0"

    def __post_init__(self) -> None:
        if min(self.iterations, self.num_envs, self.eval_envs, self.id_envs, self.max_rounds) < 1:
            raise ValueError("iterations, num_envs, eval_envs, id_envs and max_rounds must be >= 1")
        if not (self.eval_seconds > 0 and self.id_seconds > 0):
            raise ValueError(f"eval_seconds and id_seconds must be > 0 s, got {self.eval_seconds}, {self.id_seconds}")


def close_loop(task: str, run_dir: Path, ckpt: Path, plant: Mapping[str, Any], cfg: LoopConfig, out: Path, *,
               seed: int = 1, original: Mapping[str, dict] | None = None,
               progress: Callable[[str], None] = print) -> dict:
    """Steps (a)-(d) for one trained policy; writes ``out``/{plant_rollout.npz, actuators_identified.toml,
    close_loop.json} and returns the JSON-able results.

    Args:
        task: the policy's task (its training model is the task's env config).
        run_dir, ckpt: the trained policy.
        plant: the plant's env overrides (``studies.budget.PLANT``: its ``actuator.file`` holds the effects the
            identification is compared with).
        cfg: budget and settings.
        out: output folder (created).
        seed: evaluation / training seed.
        original: the original policy's metrics {"model": ..., "plant": ...} if already evaluated with
            the same evaluation settings (skips two evaluations).
    """
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    ev = eval_overrides(cfg.eval_envs, nominal=True)
    progress(f"[close-loop] (a) plant rollout of {ckpt.name}: {cfg.id_envs} envs x {cfg.id_seconds} s")
    _, ro, env, _ = evaluate(task, run_dir, ckpt, {**eval_overrides(cfg.id_envs, nominal=True), **plant}, cfg.device,
                             cfg.id_seconds, seed)
    if not env.setup.spec.coupled_model:
        raise ValueError(f"close_loop: the plant must run the coupled chain, got actuator.model={env.cfg.actuator.model!r}")
    names = list(env.joint_names)
    plant_params = env.setup.actuator_params
    log = plant_log(ro, plant_params, names, float(env.physics_dt), range(cfg.id_envs), robot=env.robot.name,
                    elastic=str(env.cfg.actuator.elastic), sensors=cfg.sensors, seed=seed, task=task,
                    policy=str(ckpt))
    del env
    model_params = _training_setup(task).actuator_params
    log_path = write_log(log, out / "plant_rollout.npz", overwrite=True)
    progress(f"[close-loop] (b) identification on {log.num_samples} samples ({log_path})")
    ident = identify(replay_data(log, model_params), max_rounds=cfg.max_rounds, alpha=cfg.alpha,
                     progress=lambda s: progress(f"[close-loop]   {s}"))
    truth = truth_of(plant_params, names)
    rows, missed = compare_with_truth(ident.fit, truth, names)
    trusted, trust_notes = trusted_instances(ident.fit, names)
    toml_path, _ = export_params(model_params, trusted, ident.fit.estimates if ident.fit else [], names,
                                 out / "actuators_identified.toml", overwrite=True)
    progress(f"[close-loop] identified {len(ident.instances)} effect instance(s) in {ident.wall_s:.1f} s; "
             f"{len(trusted)} exported to {toml_path}")
    runs: dict[str, dict] = {"original": {"run_dir": str(run_dir), "checkpoint": str(ckpt), "train_overrides": {}}}
    arms = [("retrained", {"actuator.file": str(toml_path)})] + ([("control", {})] if cfg.control else [])
    for arm, over in arms:
        progress(f"[close-loop] (c) {arm}: warm start, {cfg.iterations} it x {cfg.num_envs} envs")
        rd = train_task(task, device=cfg.device, num_envs=cfg.num_envs, seed=seed, iterations=cfg.iterations,
                        env_overrides=over, log_root=out / "logs", run_name=f"{arm}_s{seed}", resume_from=ckpt,
                        progress=progress)
        runs[arm] = {"run_dir": str(rd), "checkpoint": str(find_checkpoint(rd)), "train_overrides": over}
    for arm, r in runs.items():
        if arm == "original" and original is not None:
            r["model"], r["plant"] = dict(original["model"]), dict(original["plant"])
            continue
        progress(f"[close-loop] (d) evaluate {arm} on its training model and on the plant")
        rd, ck = Path(r["run_dir"]), Path(r["checkpoint"])
        r["model"] = evaluate(task, rd, ck, {**ev, **r["train_overrides"]}, cfg.device, cfg.eval_seconds, seed)[0]
        r["plant"] = evaluate(task, rd, ck, {**ev, **plant}, cfg.device, cfg.eval_seconds, seed)[0]
    res = {"task": task, "seed": seed, "config": asdict(cfg),
           "plant": dict(plant),
           "identification": {"log": str(log_path), "samples": int(log.num_samples),
                              "used_samples": int(ident.model.data.valid.sum()), "rows": rows, "missed": missed,
                              "ladder": [{"label": s.label, "k": s.k, "rss_held": s.rss_held, "accepted": s.accepted,
                                          "fit_held": s.fit_held} for s in ident.ladder],
                              "stop_reason": ident.stop_reason, "wall_s": ident.wall_s, "exported": str(toml_path),
                              "notes": trust_notes},
           "runs": runs, "wall_clock_s": time.time() - t0}
    (out / "close_loop.json").write_text(json.dumps(res, indent=1, default=float))
    return res


def _training_setup(task: str) -> RobotSetup:
    """The robot set-up of the task's training model (its own actuator file)."""
    return RobotSetup.from_cfg(resolve(get_task(task).env_cfg))


# ---------------------------------------------------------------------------------------- report
ARMS = (("original", "original"), ("control", "fine-tuned on the training model (control)"),
        ("retrained", "retrained on the identified model"))


def gap_table(runs: Sequence[Mapping[str, Any]], metrics: Sequence[str]) -> dict[str, dict[str, tuple[float, float]]]:
    """arm -> "gap:<metric>" / "plant:<metric>" -> (mean, std) over the given close-loop results
    (gap = plant - training model)."""
    out: dict[str, dict[str, tuple[float, float]]] = {}
    for arm, _ in ARMS:
        rows = [r["runs"][arm] for r in runs if arm in r["runs"]]
        if not rows:
            continue
        out[arm] = {}
        for k in metrics:
            gaps = np.array([float(x["plant"][k]) - float(x["model"][k]) for x in rows])
            plant = np.array([float(x["plant"][k]) for x in rows])
            out[arm][f"gap:{k}"] = (float(gaps.mean()), float(gaps.std()))
            out[arm][f"plant:{k}"] = (float(plant.mean()), float(plant.std()))
    return out


def _num(x: Any) -> str:
    return "-" if x is None else f"{float(x):.4g}"


def report_section(results: Mapping[str, Mapping[str, Any]], metrics: Sequence[str],
                   labels: Mapping[str, tuple[str, str]]) -> list[str]:
    """Markdown lines of the "Closing the loop" section for ``{"<task>/<seed>": close_loop result}``."""
    if not results:
        return []
    runs = list(results.values())
    first = runs[0]
    c = first["config"]
    idn = first["identification"]
    lines = ["## Closing the loop", "",
             f"Task {first['task']}, seeds {[r['seed'] for r in runs]}. (a) Each policy was rolled out on the plant "
             f"({c['id_envs']} envs x {c['id_seconds']} s, logged in the controller's view with the workbench's sensor "
             f"pipeline); (b) the workbench identified the plant from that log (actuator-domain replay, effects added "
             f"in groups, up to {c['max_rounds']} rounds, alpha {c['alpha']}); (c) the fitted effects were exported "
             f"into a copy of the training model's actuator file and the policy was retrained on that file from its "
             f"checkpoint (warm start, {c['iterations']} more iterations x {c['num_envs']} envs)"
             + ("; a control run got the same extra iterations on the unchanged training model" if c["control"] else "")
             + "; (d) every policy was evaluated on its training model and on the plant.", "",
             f"### Identified effects vs the plant (seed {first['seed']})", "",
             (f"{idn['used_samples']} of {idn['samples']} samples used; stop: {idn['stop_reason']}; "
              f"{idn['wall_s']:.0f} s. The true value of an effect the plant does not have is its null."), "",
             "| effect@joint | parameter | unit | plant (true) | identified | 95 % CI | inside |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in idn["rows"]:
        inside = "-" if r["inside"] is None else ("yes" if r["inside"] else "NO")
        lines.append(f"| {r['label']} | {r['param']} | {r['unit']} | {_num(r['truth'])} | {r['value']:.4g} | "
                     f"[{r['ci'][0]:.4g}, {r['ci'][1]:.4g}] | {inside} |")
    lines.append("")
    counts = []
    for r in runs:
        rows = [x for x in r["identification"]["rows"] if x["inside"] is not None]
        counts.append(f"seed {r['seed']}: {sum(x['inside'] for x in rows)} of {len(rows)} inside, missed "
                      f"{', '.join(r['identification']['missed']) or 'none'}")
    lines += ["Over seeds: " + "; ".join(counts) + ".", ""]
    if idn["notes"]:
        lines += ["Export notes: " + "; ".join(idn["notes"]) + ".", ""]
    g = gap_table(runs, metrics)
    arms = [(a, t) for a, t in ARMS if a in g]
    lines += ["### Model-to-plant gap before and after (plant - training model; mean +- std over seeds)", "",
              "| metric | unit | " + " | ".join(f"gap: {t}" for _, t in arms) + " | "
              + " | ".join(f"plant: {a}" for a, _ in arms) + " |",
              "| --- | --- | " + " | ".join("---" for _ in range(2 * len(arms))) + " |"]
    for k in metrics:
        label, unit = labels[k]
        cells = [f"{g[a][f'gap:{k}'][0]:.4g} +- {g[a][f'gap:{k}'][1]:.2g}" for a, _ in arms]
        cells += [f"{g[a][f'plant:{k}'][0]:.4g} +- {g[a][f'plant:{k}'][1]:.2g}" for a, _ in arms]
        lines.append(f"| {label} | {unit} | " + " | ".join(cells) + " |")
    lines.append("")
    return lines
