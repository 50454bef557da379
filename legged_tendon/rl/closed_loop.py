"""Close the loop: identify the plant from a policy's rollout, retrain on the identified model, and
measure the model-to-plant gap before and after.

    (a) roll the trained policy out on the plant (``play.evaluate`` with the plant overrides) and write
        the measurement log (:func:`plant_log`)
    (b) identify the plant with the workbench's actuator-domain backend (:func:`identify`) and measure
        the action delay from the command echo (:func:`action_delay`)
    (c) map the fitted effects to env overrides (``sysid.to_env``; a parameter fitted at a physical
        bound other than its null is not identified and simulated at its null, see
        :func:`trusted_instances`) and retrain: warm start from the
        checkpoint (optimizer and iteration counter too), ``iterations`` more PPO iterations on the
        training model + the identified effects; a *control* run gets the same extra iterations on the
        unchanged training model, so that "more training" and "a better model" can be told apart
    (d) evaluate every policy on its training model and on the plant: the gap is plant - model of
        each jump metric

How the rollout becomes a measurement log (what the actuator-domain replay needs, and the gaps found):

* **Controller view.** The chain's buffers (tau_cmd, tau_m, tau_j, m_pos, m_vel, the bound) are those
  of the control step's last physics substep, computed from the state at the *start* of that
  substep, while the logged q, qd are the state after it. The log therefore carries the state the
  chain saw: qd = A^-T m_vel (exact) and q = q_after - dt_sub qd_after (exact for MuJoCo's
  semi-implicit ``implicitfast`` step, q' = q + dt qd').
* **Discontinuities.** The first sample of every env and the two samples at every reset (the
  channels mix the old and the new episode; the chain's previous torque is reset) are flagged in the
  extra channel ``x_replay_invalid`` and left out of the comparison.
* **The controller's bound.** The workbench recomputes the clip bound from the logged states with the
  nominal tendon stiffness; the simulated controller uses the plant's (``stiffness_scale``). The
  replay here uses the logged ``tau_m_bound`` (what the controller clipped with).
* **Sensors.** A rollout is noise-free (float32); the log gets the workbench's sensor pipeline
  (``sysid.sensors``: encoder noise and quantisation, current-sensor ADC, joint-torque noise) on q,
  m_pos, tau_m and tau_j. Velocities stay the simulator's (an ideal estimate: at the policy rate a
  differentiated encoder would lag by half a sample) and the replay uses them (``velocity="logged"``).
* **Delay.** The plant delays the policy's *action* (the PD target), upstream of the logged motor
  command tau_cmd, so the actuator-domain replay (which starts at tau_cmd) cannot see it; the
  workbench's ``delay`` effect delays tau_cmd itself. It is measured from the command echo instead:
  the applied target ``q_target`` against the policy's ``actions`` (:func:`action_delay`).

The identification adds effects in groups: each round runs the workbench's diagnosis; for each of the
two top-ranked effects it adds that effect on every joint where it is significant, refits all added
effects jointly (``sysid.refit``) and drops members fitted at their null; a group passes if the
held-out weighted RSS falls by more than 2 per added parameter (``workflow.accepts``), and the
passing group with the larger margin over that threshold is kept (Coulomb + viscous before Stribeck
when both explain the same residual). The final
model is refitted with the full intervals (HAC + input-error bound). One (effect, joint) per round,
as ``workflow.run_loop`` does, found the same 24 effect instances on a 400-sample scripted rollout
in about four times the time (8.1-9.1 s against 2.2-2.5 s on the 2-core CPU, docs/workbench.md).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from legged_tendon.assets.actuator_params import ActuatorParams
from legged_tendon.kernels.transmission_ref import motor_to_joint_pos
from legged_tendon.measurements import Log, make_meta, write_log
from legged_tendon.rl.play import eval_overrides, evaluate
from legged_tendon.rl.rollout import Rollout
from legged_tendon.rl.runs import find_checkpoint
from legged_tendon.sysid.data import ReplayConfig, ReplayData, prepare
from legged_tendon.sysid.diagnose import diagnose
from legged_tendon.sysid.effects import EffectInstance, get_effect
from legged_tendon.sysid.export import export_params
from legged_tendon.sysid.model import Model
from legged_tendon.sysid.refit import FitResult, refit
from legged_tendon.sysid.replay import ActuatorBackend
from legged_tendon.sysid.sensors import NoiseDraws, SensorConfig, measure
from legged_tendon.sysid.to_env import fitted_to_overrides, plant_to_effects
from legged_tendon.sysid.workflow import ACCEPT_PER_PARAM, LadderStep, accepts, evaluate_step

INVALID = "x_replay_invalid"
MAX_LAG = 5  # policy steps searched by the action-delay estimate
# channels copied from the rollout unchanged (commands, the controller's own numbers, base states)
PASS_THROUGH = ("m_target", "q_target", "tau_cmd", "tau_j_safe", "tau_m_bound", "actions", "base_pos", "base_quat",
                "base_lin_vel", "base_ang_vel", "foot_force", "contact", "x_foot_z")


# ---------------------------------------------------------------------------------------- (a) the log
def plant_log(rollout: Rollout, params: ActuatorParams, joint_names: Sequence[str], substep_dt: float,
              env_ids: Sequence[int], *, robot: str, elastic: str, sensors: SensorConfig | None = None,
              seed: int = 0, **meta: Any) -> Log:
    """The measurement log of a plant rollout in the controller's view (see the module doc).

    Args:
        rollout: an ``rl.rollout.Rollout`` of a coupled-chain env.
        params: the env's actuator parameters (``env.actuator_params``).
        joint_names: the D joint names.
        substep_dt: physics substep, s (``cfg.sim.dt``).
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
    if not 0 < substep_dt <= dt:
        raise ValueError(f"substep_dt: expected 0 < dt_sub <= {dt} s (the control period), got {substep_dt}")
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
        qd = motor_to_joint_pos(g("m_vel"), A, L)
        q = g("q") - substep_dt * g("qd")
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
    notes = ("plant rollout in the controller's view (legged_tendon.rl.closed_loop): q, qd are the state the "
             f"chain saw at the last substep; envs {ids} concatenated; {INVALID} flags starts and resets")
    md = make_meta(robot, 1.0 / dt, list(joint_names), source="play", conventions={"tendon_stretch": elastic},
                   notes=notes, **extra, **meta)
    return Log(chans, md)


def replay_data(log: Log, params: ActuatorParams) -> ReplayData:
    """The log prepared for the actuator-domain replay: logged velocities, the log's encoder
    convention, samples flagged in ``x_replay_invalid`` left out, and the logged controller bound
    (``tau_m_bound``) used for the clip instead of the recomputed one."""
    data = prepare(log, params, ReplayConfig(velocity="logged"))
    valid = data.valid.copy()
    if INVALID in log:
        valid &= log[INVALID][:, 0] < 0.5
    inputs = data.inputs
    if "tau_m_bound" in log:
        inputs = inputs.with_signals(bound=np.ascontiguousarray(log["tau_m_bound"]))
    return replace(data, inputs=inputs, valid=valid, train=data.train & valid, held=data.held & valid)


# ---------------------------------------------------------------------------------------- (b) identify
@dataclass
class Identification:
    """Result of :func:`identify`.

    Attributes:
        model: the final model (nominal chain + accepted effects).
        fit: the final refit with intervals (None when nothing was added).
        ladder: the nominal model and every tried group (accepted or not).
        stop_reason: why the rounds ended.
        wall_s: seconds spent.
    """

    model: Model
    fit: FitResult | None
    ladder: list[LadderStep]
    stop_reason: str
    wall_s: float

    @property
    def instances(self) -> tuple[EffectInstance, ...]:
        return self.model.instances


def _at_null(fit: FitResult, inst: EffectInstance, names: Sequence[str]) -> bool:
    """Every parameter of ``inst`` fitted at its null value."""
    label = inst.label(names)
    for p in inst.effect.params:
        if p.nuisance:
            continue
        e = fit.estimate(label, p.name)
        if abs(e.value - p.null) > 1e-4 * p.scale:
            return False
    return True


def _margin(step: LadderStep, current: LadderStep) -> float:
    """Held-out RSS reduction beyond the acceptance threshold (2 per added parameter)."""
    return current.rss_held - step.rss_held - ACCEPT_PER_PARAM * (step.k - current.k)


def identify(data: ReplayData, *, max_rounds: int = 6, alpha: float = 0.01, effects: Sequence[str] | None = None,
             tries: int = 2, progress: Callable[[str], None] | None = None) -> Identification:
    """Diagnose and refit in groups (see the module doc) on a prepared log.

    Args:
        data: from :func:`replay_data` (or ``sysid.data.prepare``).
        max_rounds: at most this many groups are added.
        alpha: family-wise error rate of the diagnosis.
        effects: effect names to test (default: every registered effect).
        tries: distinct effects (the top-ranked ones) tried per round; of the groups that pass the
            acceptance test the one with the largest margin (held-out RSS reduction minus 2 per added
            parameter) is kept.
        progress: optional callable(str).
    """
    if max_rounds < 1 or tries < 1:
        raise ValueError(f"max_rounds and tries must be >= 1, got {max_rounds}, {tries}")
    say = progress or (lambda s: None)
    t0 = time.time()
    names = data.joint_names
    model = ActuatorBackend(data.params, (), data.config).model(data)
    nominal = model.with_instances(())
    current = evaluate_step(model, "nominal")
    ladder = [current]
    reason = f"reached the maximum of {max_rounds} groups"
    for rnd in range(max_rounds):
        diag = diagnose(model, effects=effects, alpha=alpha)
        sig = diag.significant
        if not sig:
            reason = "no significant candidate effect left"
            break
        order = list(dict.fromkeys(c.name for c in sig))
        best: tuple[Model, LadderStep] | None = None
        for name in order[:tries]:
            group = [c for c in sig if c.name == name]
            label = f"+ {name}@" + ",".join(names[c.joint] for c in group)
            say(f"round {rnd + 1}: refitting with {len(group)} x {name}")
            with np.errstate(over="ignore", invalid="ignore"):  # interval checks of tried, unidentified groups
                fit = refit(nominal, list(model.instances) + [c.instance() for c in group], eiv=0)
                keep = [i for i in fit.instances[len(model.instances):] if not _at_null(fit, i, names)]
                if keep and len(keep) < len(group):
                    fit = refit(nominal, list(fit.instances[:len(model.instances)]) + keep, eiv=0)
            if not keep:
                continue
            new = model.with_instances(fit.instances)
            step = evaluate_step(new, label, fit)
            step.d_aic, step.d_bic = step.aic - current.aic, step.bic - current.bic
            step.accepted = False
            ladder.append(step)
            ok = accepts(step, current)
            say(f"  held-out RSS {current.rss_held:.4g} -> {step.rss_held:.4g} ({'passes' if ok else 'fails'})")
            if ok and (best is None or _margin(step, current) > _margin(best[1], current)):
                best = (new, step)
        if best is None:
            reason = "no candidate group improved the held-out error"
            break
        model, current = best
        current.accepted = True
    fit = refit(nominal, list(model.instances)) if model.instances else None
    if fit is not None:
        model = model.with_instances(fit.instances)
    return Identification(model, fit, ladder, reason, time.time() - t0)


def trusted_instances(fit: FitResult | None, names: Sequence[str]) -> tuple[list[EffectInstance], list[str]]:
    """The fitted instances for simulation: a parameter fitted *at a physical bound other than its
    null* is not identified (the data push it there; its interval reaches the bound) and is set to its
    null; an instance left at its null is dropped. Returns (instances, one note per change)."""
    if fit is None:
        return [], []
    out, notes = [], []
    for inst in fit.instances:
        theta = np.array(inst.theta, dtype=np.float64)
        label = inst.label(names)
        for k, p in enumerate(inst.effect.params):
            e = fit.estimate(label, p.name)
            if e.at_bound and abs(e.value - p.null) > 1e-4 * p.scale:
                notes.append(f"{label}.{p.name} = {e.value:.4g} {p.unit} sits at its physical bound (not identified): "
                             f"simulated at its null {p.null:g}")
                theta[k] = p.null
        if np.array_equal(theta, inst.effect.null()):
            notes.append(f"{label}: nothing identified, left out")
            continue
        out.append(inst.with_theta(theta))
    return out, notes


@dataclass(frozen=True)
class DelayEstimate:
    """Action delay from the command echo.

    Attributes:
        steps: whole policy steps between the policy's action and the applied target.
        seconds: steps * dt.
        rms: relative residual RMS of q_target ~ a + b actions[t - k] per lag k = 0..MAX_LAG (the
            delay is the minimum; ~0 for an exact echo).
    """

    steps: int
    seconds: float
    rms: tuple[float, ...]


def action_delay(log: Log, max_lag: int = MAX_LAG) -> DelayEstimate:
    """Lag between the policy's ``actions`` and the applied target ``q_target``: per joint the affine
    fit q_target[t] = a + b actions[t - k] over windows without flagged samples, summed over joints;
    the lag with the smallest residual wins. ValueError without the two channels."""
    for ch in ("actions", "q_target"):
        if ch not in log:
            raise ValueError(f"action_delay: the log has no {ch!r} channel")
    a, y = log["actions"], log["q_target"]
    T = a.shape[0]
    bad = log[INVALID][:, 0] > 0.5 if INVALID in log else np.zeros(T, bool)
    rms = []
    for k in range(max_lag + 1):
        ok = np.ones(T, bool)
        ok[:k] = False
        for s in range(k + 1):  # no flagged sample in [t - k, t]
            ok[s:] &= ~bad[:T - s] if s else ~bad
        t = np.flatnonzero(ok)
        num = den = 0.0
        for j in range(a.shape[1]):
            x, yy = a[t - k, j], y[t, j]
            if np.std(x) == 0 or np.std(yy) == 0:
                continue
            X = np.stack([np.ones_like(x), x], axis=1)
            coef = np.linalg.lstsq(X, yy, rcond=None)[0]
            num += float(np.sum((yy - X @ coef) ** 2))
            den += float(np.sum((yy - yy.mean()) ** 2))
        rms.append(math.sqrt(num / den) if den > 0 else math.inf)
    k = int(np.argmin(rms))
    dt = float(np.median(np.diff(log.time)))
    return DelayEstimate(k, k * dt, tuple(rms))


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


# ---------------------------------------------------------------------------------------- (c) retrain
def train_on(task_name: str, env_overrides: Mapping[str, Any], *, seed: int, iterations: int, num_envs: int,
             device: str, log_root: Path, run_name: str, resume: Path | None = None) -> Path:
    """Train ``task_name`` on its env config + ``env_overrides`` (``iterations`` PPO iterations; with
    ``resume`` a warm start: weights, optimizer and iteration counter from that checkpoint). Returns
    the run folder (configs saved, as ``rl.train.train`` does)."""
    from legged_tendon.envs.base.config import resolve
    from legged_tendon.envs.base.legged_robot_config import runner_dict
    from legged_tendon.envs.registry import get_task
    from legged_tendon.rl.runner import Runner, save_configs
    from legged_tendon.rl.runs import new_run_dir
    from legged_tendon.rl.train import seed_everything

    if iterations < 1 or num_envs < 1:
        raise ValueError(f"iterations and num_envs must be >= 1, got {iterations}, {num_envs}")
    task = get_task(task_name)
    env_cfg = resolve(task.env_cfg, {"env.num_envs": num_envs, **env_overrides})
    train_cfg = resolve(task.train_cfg, {"seed": seed, "runner.max_iterations": iterations,
                                         "runner.run_name": run_name})
    seed_everything(seed)
    env = task.env_class(env_cfg, device=device, seed=seed)
    runner_cfg = runner_dict(train_cfg)
    run_dir = new_run_dir(train_cfg.runner.experiment_name, run_name, log_root)
    save_configs(run_dir, task_name, env_cfg, runner_cfg,
                 {"seed": seed, "iterations": iterations, "num_envs": num_envs, "device": device,
                  "resume": str(resume) if resume else None, "env_overrides": dict(env_overrides)})
    runner = Runner(env, runner_cfg, str(run_dir), device=device)
    if resume is not None:
        runner.load(str(resume), map_location=device)
    runner.learn(iterations, init_at_random_ep_len=True)
    return run_dir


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
        plant: the plant's env overrides (e.g. ``experiments.PLANT``); its ``plant.*`` keys are the truth
            the identification is compared with.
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
    if env.cfg.actuator.model != "coupled":
        raise ValueError(f"close_loop: the plant must run the coupled chain, got actuator.model={env.cfg.actuator.model!r}")
    params, names, policy_dt = env.actuator_params, list(env.joint_names), float(env.dt)
    log = plant_log(ro, params, names, float(env.cfg.sim.dt), range(cfg.id_envs), robot=env.robot.name,
                    elastic=str(env.cfg.actuator.elastic), sensors=cfg.sensors, seed=seed, task=task,
                    policy=str(ckpt))
    del env
    log_path = write_log(log, out / "plant_rollout.npz", overwrite=True)
    progress(f"[close-loop] (b) identification on {log.num_samples} samples ({log_path})")
    ident = identify(replay_data(log, params), max_rounds=cfg.max_rounds, alpha=cfg.alpha,
                     progress=lambda s: progress(f"[close-loop]   {s}"))
    delay = action_delay(log)
    truth = plant_to_effects(plant, names, params, policy_dt)
    rows, missed = compare_with_truth(ident.fit, truth, names)
    true_delay = round(sum(t["params"]["d"] for t in truth if t["name"] == "delay") / policy_dt)
    toml_path, _ = export_params(params, list(ident.instances), ident.fit.estimates if ident.fit else [], names,
                                 out / "actuators_identified.toml", overwrite=True)
    trusted, trust_notes = trusted_instances(ident.fit, names)
    mapped = fitted_to_overrides(trusted, names, params, policy_dt, action_delay_s=delay.seconds, strict=False)
    progress(f"[close-loop] identified {len(ident.instances)} effect instance(s) in {ident.wall_s:.1f} s, action "
             f"delay {delay.steps} step(s); mapped to {mapped.overrides}")
    runs: dict[str, dict] = {"original": {"run_dir": str(run_dir), "checkpoint": str(ckpt), "train_overrides": {}}}
    arms = [("retrained", dict(mapped.overrides))] + ([("control", {})] if cfg.control else [])
    for arm, over in arms:
        progress(f"[close-loop] (c) {arm}: warm start, {cfg.iterations} it x {cfg.num_envs} envs")
        rd = train_on(task, over, seed=seed, iterations=cfg.iterations, num_envs=cfg.num_envs, device=cfg.device,
                      log_root=out / "logs", run_name=f"{arm}_s{seed}", resume=ckpt)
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
                              "action_delay": {"steps": delay.steps, "seconds": delay.seconds, "rms": list(delay.rms),
                                               "truth_steps": true_delay},
                              "ladder": [{"label": s.label, "k": s.k, "rss_held": s.rss_held, "accepted": s.accepted,
                                          "fit_held": s.fit_held} for s in ident.ladder],
                              "stop_reason": ident.stop_reason, "wall_s": ident.wall_s, "exported": str(toml_path),
                              "mapped_overrides": mapped.overrides, "notes": trust_notes + list(mapped.notes)},
           "runs": runs, "wall_clock_s": time.time() - t0}
    (out / "close_loop.json").write_text(json.dumps(res, indent=1, default=float))
    return res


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
             f"in groups, up to {c['max_rounds']} rounds, alpha {c['alpha']}) and the action delay was measured from "
             f"the command echo; (c) the fitted effects were mapped to env overrides (`legged_tendon.sysid.to_env`) "
             f"and the policy was retrained from its checkpoint (warm start, {c['iterations']} more iterations x "
             f"{c['num_envs']} envs) on the training model + the identified effects"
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
    d = idn["action_delay"]
    lines.append(f"| action delay (command echo) | steps | policy steps | {d['truth_steps']} | {d['steps']} | "
                 f"exact (relative residual {min(d['rms']):.1e}) | {'yes' if d['steps'] == d['truth_steps'] else 'NO'} |")
    lines.append("")
    counts = []
    for r in runs:
        rows = [x for x in r["identification"]["rows"] if x["inside"] is not None]
        counts.append(f"seed {r['seed']}: {sum(x['inside'] for x in rows)} of {len(rows)} inside, missed "
                      f"{', '.join(r['identification']['missed']) or 'none'}, delay "
                      f"{r['identification']['action_delay']['steps']} (true "
                      f"{r['identification']['action_delay']['truth_steps']})")
    lines += ["Over seeds: " + "; ".join(counts) + ".", ""]
    if idn["notes"]:
        lines += ["Mapping notes: " + "; ".join(idn["notes"]) + ".", ""]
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
