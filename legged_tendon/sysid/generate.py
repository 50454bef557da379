"""Hidden-effect data: measurement logs from the model plus chosen effects and a sensor pipeline.

    motion + commands         scripted excitation (:mod:`.excitation`) or any Log with q, qd, tau_cmd
                              (e.g. a jumping rollout written by play.py); treated as the true states
    plant                     the workbench's chain (nominal parameters) + the hidden effects, on the
                              true states; the controller clips with the bound it computes from the
                              *measured* states (as a real controller does)
    sensors                   :mod:`.sensors` (noise, quantisation, velocity filter, delay)
    log                       q, qd, m_pos, m_vel, tau_cmd, tau_m, tau_j, tau_m_bound, tau_j_safe and
                              meta["hidden_effect"] = {name, joint, params, visibility,
                              effects: [...]} (visibility: the effect's noise-free output change in
                              noise variances; random parameters are redrawn below ``min_visibility``),
                              meta["sensor_pipeline"] (noise floors, delay)

The controller's bound depends on the measured motor torque of the previous sample and on the encoder
reading, which depend on the plant: the plant and the bound are iterated to their fixed point (the
dependence is causal, so this is the sequential solution).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from legged_tendon.actuator.effects import EffectError, EffectInstance, get_effect
from legged_tendon.actuator.numpy_chain import ELASTIC, ChainInputs, controller_bound, run_chain, workbench_spec
from legged_tendon.assets.actuator_params import ActuatorParams
from legged_tendon.assets.robot_params import RobotParams
from legged_tendon.kernels.transmission_ref import joint_to_motor_pos
from legged_tendon.measurements import Log, LogError, make_meta, validate_log
from legged_tendon.sysid.excitation import ExcitationConfig, excitation
from legged_tendon.sysid.sensors import NoiseDraws, SensorConfig, measure, noise_floor

MAX_FIXED_POINT_ITERATIONS = 500
MAX_REDRAWS = 50


@dataclass(frozen=True)
class HiddenEffect:
    """An effect to hide in generated data.

    Attributes:
        name: registered effect name.
        joint: joint name (e.g. "left_knee_pitch") or column index.
        params: parameter values by name; None = random within the effect's ``gen`` ranges
            (missing names are drawn too).
    """

    name: str
    joint: str | int
    params: dict[str, float] | None = None


@dataclass(frozen=True)
class GeneratorConfig:
    """Everything the generator needs besides robot parameters and hidden effects.

    Attributes:
        excitation, sensors: scripted excitation and sensor pipeline.
        elastic: what the motor encoders see of the tendon stretch ("stretch": all of it, physical;
            "residual"/"none": as the simulator's encoders).
        clip_mode: bound mode of the simulated controller's clip (None: the parameter file's).
        seed: random seed (excitation, effect parameters, noise).
        min_visibility: random effect parameters are redrawn (up to 50 times) until the effect changes
            the noise-free outputs by at least this many noise variances in total (sum over samples and
            columns of (change / noise floor)^2): a hidden effect the data cannot show is not a test.
    """

    excitation: ExcitationConfig = field(default_factory=ExcitationConfig)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    elastic: str = "stretch"
    clip_mode: str | None = None
    seed: int = 0
    min_visibility: float = 200.0

    def __post_init__(self) -> None:
        if self.elastic not in ELASTIC:
            raise ValueError(f"elastic: expected one of {ELASTIC}, got {self.elastic!r}")
        if not self.min_visibility >= 0:
            raise ValueError(f"min_visibility: expected >= 0, got {self.min_visibility}")


def joint_index(joint: str | int, joint_names: Sequence[str]) -> int:
    """Column index of a joint given by name or index; EffectError if unknown."""
    if isinstance(joint, (int, np.integer)) and not isinstance(joint, bool):
        if not 0 <= int(joint) < len(joint_names):
            raise EffectError(f"joint index {joint} outside [0, {len(joint_names)})")
        return int(joint)
    if joint not in joint_names:
        raise EffectError(f"unknown joint {joint!r} (joints: {', '.join(joint_names)})")
    return list(joint_names).index(joint)


def resolve_hidden(hidden: Sequence[HiddenEffect], inputs: ChainInputs, rng: np.random.Generator
                   ) -> list[EffectInstance]:
    """Effect instances for the hidden effects (random parameters where not given)."""
    out = []
    for h in hidden:
        eff = get_effect(h.name)
        j = joint_index(h.joint, inputs.joint_names)
        if not eff.applicable(inputs, j):
            raise EffectError(f"effect {h.name!r} does not apply to joint {inputs.joint_names[j]!r}")
        theta = eff.random_params(rng, inputs, j)
        if h.params:
            given = eff.to_vector(h.params)
            for i, p in enumerate(eff.params):
                if p.name in h.params:
                    theta[i] = given[i]
        out.append(EffectInstance(eff, j, theta))
    return out


def _motion_from_log(log: Log) -> dict[str, np.ndarray]:
    validate_log(log, required=["q", "qd", "tau_cmd"], source=str(log.meta.get("source", "source log")))
    return {"time": log.time - log.time[0], "q": log["q"], "qd": log["qd"], "tau_cmd": log["tau_cmd"]}


def generate(params: ActuatorParams, robot: RobotParams, hidden: Sequence[HiddenEffect] = (),
             config: GeneratorConfig = GeneratorConfig(), source_log: Log | None = None) -> Log:
    """Generate a measurement log with hidden effects.

    Args:
        params: nominal actuator parameters (the model the workbench starts from).
        robot: robot geometry (default pose and joint ranges for the scripted motion).
        hidden: effects to hide (none: data of the nominal model).
        config: excitation, sensors, encoder convention, seed.
        source_log: use this log's q, qd, tau_cmd (and time) instead of the scripted excitation; its
            other channels (base, contacts, actions ...) are kept.

    Returns:
        The Log (validated).
    """
    rng = np.random.default_rng(config.seed)
    if source_log is not None:
        sig = _motion_from_log(source_log)
        rate = source_log.rate_hz
        names = source_log.joint_names
    else:
        sig = excitation(config.excitation, params, robot, rng)
        rate = config.excitation.rate_hz
        names = [f"{leg}_{j}" for leg in ("left", "right") for j in
                 ("hip_pitch", "hip_roll", "hip_yaw", "knee_pitch", "ankle_pitch")]
    dt = 1.0 / rate
    q, qd, tau_cmd = sig["q"], sig["qd"], sig["tau_cmd"]
    T, D = q.shape
    M = params.joints_per_leg
    if D % M:
        raise LogError(f"source log: {D} joints do not fit robot {params.robot!r} with {M} joints per leg")
    L = D // M
    A = params.torque_map()
    peak = np.tile(params.peak_torque, L)
    spec = workbench_spec(params, names, config.elastic)
    inputs = ChainInputs.build(spec, tau_cmd=tau_cmd, bound=np.tile(peak, (T, 1)), q=q, qd=qd, dt=dt,
                               encoder_torque="same")
    floor = noise_floor(config.sensors, params, L)
    nominal_out, _ = run_chain(inputs, [])
    instances = resolve_hidden(hidden, inputs, rng)
    visibility = [_visibility(inputs, inst, nominal_out, floor) for inst in instances]
    for _ in range(MAX_REDRAWS):
        low = [k for k, v in enumerate(visibility) if v < config.min_visibility and not _fully_given(hidden[k], instances[k])]
        if not low:
            break
        redraw = resolve_hidden([hidden[k] for k in low], inputs, rng)
        for k, inst in zip(low, redraw):
            instances[k] = inst
            visibility[k] = _visibility(inputs, inst, nominal_out, floor)
    noise = NoiseDraws.draw(rng, (T, D))
    rigid = joint_to_motor_pos(q, A, L)
    w0 = joint_to_motor_pos(qd[:1], A, L)[0]
    bound = inputs.bound
    for _ in range(MAX_FIXED_POINT_ITERATIONS):
        s, _ = run_chain(inputs.with_signals(bound=bound), instances)
        meas = measure(config.sensors, dt, q, rigid + s.enc[0], s.outputs()["tau_m"][0], s.tau_j_meas[0], peak, noise,
                       qd[0], w0)
        prev = np.vstack([meas["tau_m"][:1], meas["tau_m"][:-1]])
        b = controller_bound(spec, meas["q"], meas["qd"], meas["m_pos"], prev, config.clip_mode)
        change = float(np.max(np.abs(b["tau_m_bound"] - bound)))
        bound = b["tau_m_bound"]
        if change == 0.0:
            break
    else:
        raise RuntimeError(f"generator: plant and controller bound did not converge in "
                           f"{MAX_FIXED_POINT_ITERATIONS} iterations (last change {change:.3g} N*m)")
    chans = {"time": sig["time"], "q": meas["q"], "qd": meas["qd"], "m_pos": meas["m_pos"], "m_vel": meas["m_vel"],
             "tau_cmd": tau_cmd, "tau_m": meas["tau_m"], "tau_j": meas["tau_j"], "tau_m_bound": b["tau_m_bound"],
             "tau_j_safe": b["tau_j_safe"]}
    effects_meta = [{"name": inst.name, "joint": names[inst.joint], "joint_index": inst.joint,
                     "params": inst.effect.to_dict(inst.theta),
                     "units": {p.name: p.unit for p in inst.effect.params}, "visibility": vis}
                    for inst, vis in zip(instances, visibility)]
    hidden_meta = dict(effects_meta[0]) if effects_meta else {"name": "none", "joint": None, "params": {}}
    hidden_meta["effects"] = effects_meta
    extra = {"hidden_effect": hidden_meta, "sensor_pipeline": config.sensors.meta(dt, peak),
             "generator": {"seed": config.seed, "elastic": config.elastic,
                           "excitation": None if source_log is not None else _jsonable(asdict(config.excitation)),
                           "motion": "source log" if source_log is not None else "scripted (prescribed motion)"}}
    if source_log is not None:
        keep = {k: v for k, v in source_log.channels.items() if k not in chans}
        chans.update(keep)
        meta = dict(source_log.meta)
        meta.update(extra)
        meta["source"] = "generator"
        meta.setdefault("conventions", {})
        meta["conventions"] = dict(meta["conventions"], tendon_stretch=config.elastic)
    else:
        meta = make_meta(params.robot, rate, names, source="generator", conventions={"tendon_stretch": config.elastic},
                         notes="hidden-effect data from legged_tendon.sysid.generate", **extra)
    log = Log(chans, meta)
    validate_log(log, source="generator")
    return log


def _fully_given(h: HiddenEffect, inst: EffectInstance) -> bool:
    return bool(h.params) and set(h.params) >= set(inst.effect.param_names())


def _visibility(inputs: ChainInputs, inst: EffectInstance, nominal, floor: dict[str, np.ndarray]) -> float:
    """Sum of squared noise-free output changes caused by the effect, in noise variances."""
    sig, _ = run_chain(inputs, [inst])
    out, ref = sig.outputs(), nominal.outputs()
    return float(sum(np.sum(((out[c][0] - ref[c][0]) / np.maximum(floor[c], 1e-9)) ** 2) for c in out))


def _jsonable(d: dict) -> dict:
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}
