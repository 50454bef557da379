"""Turn a measurement Log into what the actuator-domain replay needs (:class:`ReplayData`).

* **Alignment.** A declared sensor delay (``meta["sensor_pipeline"]["delay_s"]`` or
  ``ReplayConfig.sensor_delay``) means a measurement logged at tick t was taken at t - delay. The
  physics inputs and the measured outputs are shifted back by it (whole samples); the command is not.
  The last delay samples (and the first sample) are not valid.
* **Controller view.** The clip bound is recomputed from the channels exactly as logged (what the
  controller saw at each tick), with the previously logged applied torque.
* **State estimate.** ``velocity="logged"`` uses q and qd as logged; ``"offline"`` (default) smooths q
  and re-derives qd from it with a zero-phase Savitzky-Golay filter (cubic, window ``sg_window_s``):
  no lag of a real-time velocity filter, and less encoder noise in the inputs of the effects (an
  errors-in-variables bias otherwise). The measured encoder error uses the raw q.
* **Split.** Blocks of ``block_s`` seconds; every ``round(1 / holdout_fraction)``-th block is held out.
* **Derived channel.** enc_err = m_pos - A^T q (rad, motor side): what the motor encoders read beyond
  the rigid transmission (tendon stretch, slack, backlash, coupling error).
* **Simulated rollouts** (``play.py``, ``rl.rollout``) are measurements too: they carry the joint state
  the controller read (``x_q_ctrl``, ``x_qd_ctrl``), which the replay then uses (exact, noise-free: the
  logged velocity is kept), and the replay clips with the logged bound (the controller's own): the interval
  [tau_m_bound_lo, tau_m_bound], or [-tau_m_bound, tau_m_bound] for a log without the lower end.
  Samples flagged in ``x_replay_invalid`` (the first one, resets) are left out.
* **Gaps.** Around every gap in time (a step over 1.5 sample periods: dropped samples, a logger pause;
  ``measurements.gaps``) the samples from half the velocity filter's window before it to ``gap_settle_s``
  after it are not valid: the replay runs across the gap as if it were contiguous, so the chain's memory and
  the velocity filter need that long to be right again. ``ReplayData.warnings`` says how many were left out.
* **One side of the transmission.** A log with only motor encoders (or only joint encoders) gets the other
  side through the rigid transmission, and a missing qd by differentiation (``sysid.one_side``, with a
  warning); enc_err is then not compared.
* **Unit plausibility.** A joint or motor angle that looks like degrees, or a torque off by a gear
  ratio, gives a warning in ``ReplayData.warnings`` (the command line prints them).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.signal import savgol_filter

from legged_tendon.actuator.numpy_chain import (
    ELASTIC,
    ENCODER_TORQUE,
    OUTPUTS,
    ChainInputs,
    controller_bound,
    workbench_spec,
)
from legged_tendon.assets.actuator_params import ActuatorParams
from legged_tendon.kernels.transmission_ref import joint_to_motor_pos
from legged_tendon.measurements import BIPED_JOINT_NAMES, CTRL_Q, CTRL_QD, REPLAY_INVALID, Log, LogError, validate_log
from legged_tendon.measurements.clean import clean_log
from legged_tendon.measurements.dropouts import describe_dropouts
from legged_tendon.measurements.gaps import describe_gaps, gap_starts
from legged_tendon.measurements.joint_order import to_robot_order
from legged_tendon.sysid.log_checks import dead_channel, dead_columns, flipped_columns, unit_warnings
from legged_tendon.sysid.metrics import robust_sigma
from legged_tendon.sysid.one_side import complete_sides, derived_origin, require_logged
from legged_tendon.sysid.pd_command import attach_gains, pd_command
from legged_tendon.sysid.phases import phase_labels
from legged_tendon.sysid.resolution import output_resolution
from legged_tendon.sysid.velocity_checks import velocity_warnings

REQUIRED = ("q", "qd", "m_pos", "tau_cmd")  # what the replay computes with (q / qd / m_pos filled when missing)
SG_ORDER = 3  # polynomial order of the offline Savitzky-Golay state estimate
VELOCITY = ("logged", "offline")


@dataclass(frozen=True)
class ReplayConfig:
    """How a log is replayed through the actuator chain.

    Attributes:
        velocity: "logged" or "offline" (see module doc); None: "logged" for a simulated rollout in the
            controller's view, else "offline".
        elastic: encoder convention "none" | "residual" | "stretch"; None = the log's
            ``conventions["tendon_stretch"]``, else "none" (theta_m = A^T q, the schema's convention).
        sensor_delay: s; None = the log's ``sensor_pipeline.delay_s``, else 0.
        clip_mode: bound mode of the controller's clip (None = the parameter file's).
        holdout_fraction: share of blocks held out (0 < f <= 0.5).
        block_s: block length of the split, s.
        sg_window_s: Savitzky-Golay window for the offline velocity, s.
        channels: output channels to use when present (subset of tau_m, tau_j, enc_err).
        gap_settle_s: samples this long after a gap in time (and half the velocity filter's window before
            it) are left out of the fit, s.
        encoder_torque: which logged sample's torque stretches the tendon in an encoder reading: "same"
            (default: encoders and torque sensed together, and simulator logs taken every few physics
            steps) or "previous" (a log at the simulator's own physics step).
    """

    velocity: str | None = None
    elastic: str | None = None
    sensor_delay: float | None = None
    clip_mode: str | None = None
    holdout_fraction: float = 1.0 / 3.0
    block_s: float = 0.25
    sg_window_s: float = 0.02
    channels: tuple[str, ...] = OUTPUTS
    encoder_torque: str = "same"
    gap_settle_s: float = 0.1

    def __post_init__(self) -> None:
        if self.encoder_torque not in ENCODER_TORQUE:
            raise ValueError(f"encoder_torque: expected one of {ENCODER_TORQUE}, got {self.encoder_torque!r}")
        if self.velocity is not None and self.velocity not in VELOCITY:
            raise ValueError(f"velocity: expected one of {VELOCITY}, got {self.velocity!r}")
        if self.elastic is not None and self.elastic not in ELASTIC:
            raise ValueError(f"elastic: expected one of {ELASTIC}, got {self.elastic!r}")
        if self.sensor_delay is not None and not 0 <= self.sensor_delay < 1.0:
            raise ValueError(f"sensor_delay: expected 0 <= delay < 1 s, got {self.sensor_delay}")
        if not 0 < self.holdout_fraction <= 0.5:
            raise ValueError(f"holdout_fraction: expected 0 < f <= 0.5, got {self.holdout_fraction}")
        if not self.block_s > 0:
            raise ValueError(f"block_s: expected > 0 s, got {self.block_s}")
        if not 0 <= self.gap_settle_s < 10.0:
            raise ValueError(f"gap_settle_s: expected 0 <= settle < 10 s, got {self.gap_settle_s}")
        bad = [c for c in self.channels if c not in OUTPUTS]
        if bad or not self.channels:
            raise ValueError(f"channels: expected a non-empty subset of {OUTPUTS}, got {self.channels}")


@dataclass
class ReplayData:
    """A log prepared for the replay.

    Attributes:
        log: the source log.
        params: actuator parameters used.
        config: the replay configuration.
        inputs: chain inputs (physics view, aligned).
        measured: channel -> (T, D) measured outputs, aligned.
        valid: (T,) samples usable for comparison.
        train, held: (T,) masks of the two splits (both within ``valid``).
        phases: (T,) phase names.
        bound: recomputed controller bound {"tau_m_bound", "tau_m_bound_lo", "tau_j_safe", "tau_j_safe_lo"} (T, D),
            controller view (upper and lower ends of the intervals).
        delay_samples: the sensor delay in samples.
        q_meas, qd_meas: joint position and velocity as logged, aligned (before the state estimate).
        sigma: channel -> (D,) noise scale per column (set by the model: inf = column unused).
        left_out: channel -> (D,) True for a column that no fit or test uses: its sensor is dead (a torque column,
            or the encoder error of a motor encoder, that holds one value for the whole log while the joints move)
            or its sign convention is flipped (log_checks.flipped_columns).
        resolution: channel -> (D,) standard deviation of the sensors' rounding noise in that column's units,
            from the logged values' quantisation step (``sysid.resolution``; 0: no step found).
    """

    log: Log
    params: ActuatorParams
    config: ReplayConfig
    inputs: ChainInputs
    measured: dict[str, np.ndarray]
    valid: np.ndarray
    train: np.ndarray
    held: np.ndarray
    phases: np.ndarray
    bound: dict[str, np.ndarray]
    delay_samples: int
    q_meas: np.ndarray | None = None
    qd_meas: np.ndarray | None = None
    sigma: dict[str, np.ndarray] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    left_out: dict[str, np.ndarray] = field(default_factory=dict)
    resolution: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.inputs.joint_names

    @property
    def channels(self) -> tuple[str, ...]:
        return tuple(self.measured)

    def mask(self, split: str) -> np.ndarray:
        """Sample mask of "train", "held" or "all" (valid samples)."""
        if split == "train":
            return self.train
        if split == "held":
            return self.held
        if split == "all":
            return self.valid
        raise ValueError(f"split: expected 'train', 'held' or 'all', got {split!r}")


def _shift_back(x: np.ndarray, n: int) -> np.ndarray:
    """y[t] = x[t + n] (the last n samples repeat the last value)."""
    if n == 0:
        return x.copy()
    return np.concatenate([x[n:], np.repeat(x[-1:], n, axis=0)], axis=0)


def _sensor_delay(log: Log, cfg: ReplayConfig) -> float:
    if cfg.sensor_delay is not None:
        return float(cfg.sensor_delay)
    sp = log.meta.get("sensor_pipeline") or {}
    d = sp.get("delay_s", 0.0) if isinstance(sp, dict) else 0.0
    if isinstance(d, bool) or not isinstance(d, (int, float)) or not 0 <= d < 1:
        raise LogError(f"metadata sensor_pipeline.delay_s must be a number in [0, 1) s, got {d!r}")
    return float(d)


def _elastic(log: Log, cfg: ReplayConfig) -> str:
    if cfg.elastic is not None:
        return cfg.elastic
    conv = (log.meta.get("conventions") or {}).get("tendon_stretch", "none")
    if conv not in ELASTIC:
        raise LogError(f"metadata conventions.tendon_stretch must be one of {ELASTIC}, got {conv!r}")
    return conv


def _around(first: np.ndarray, last: np.ndarray, before: int, after: int, T: int) -> np.ndarray:
    """(T,) mask of samples ``first[k] - before`` up to ``last[k] + after`` (exclusive) for every event k."""
    cut = np.zeros(T, dtype=bool)
    for a, b in zip(first, last):
        cut[max(0, a - before): b + after] = True
    return cut


def robot_joint_names(params: ActuatorParams) -> tuple[str, ...] | None:
    """The robot's joint names in its order for ``params``: the biped's (``measurements.BIPED_JOINT_NAMES``) when
    the file has its joints per leg; None for another robot (its logs are taken in column order)."""
    if len(BIPED_JOINT_NAMES) != 2 * params.joints_per_leg:
        return None
    return BIPED_JOINT_NAMES


def prepare(log: Log, params: ActuatorParams, config: ReplayConfig = ReplayConfig(), source: str = "") -> ReplayData:
    """Validate a log and prepare it for the actuator-domain replay.

    Raises:
        LogError: the log is malformed, lacks a needed channel, or does not fit the robot.
    """
    src = source or str(log.meta.get("source", "log"))
    # repeats left out, encoder wraps unwrapped, spikes and NaN/inf samples interpolated (left out of the fit below)
    cleaned = clean_log(log, src)
    log, raw_log, dropped, repeats = cleaned.log, cleaned.unfilled, cleaned.dropped, cleaned.repeats
    pd = require_logged(log, src)  # tau_cmd (or a PD controller's targets and gains), and q or m_pos
    log = attach_gains(log, pd) if pd is not None else log  # gains as columns: they follow the reordering
    names = robot_joint_names(params)
    log, note = (to_robot_order(log, names, params.joints_per_leg, source=src) if names else (log, None))  # by name
    if log.num_joints % params.joints_per_leg == 0:  # else the error below names the misfit
        A, L = params.torque_map(), log.num_joints // params.joints_per_leg
        log, side_notes, derived = complete_sides(log, A, L, src)
        if pd is not None:
            log, pd_note = pd_command(log, pd, A, L, src)
            side_notes += (pd_note,)
        try:
            validate_log(log, required=list(REQUIRED), source=src)
        except LogError as exc:  # a derived channel's problem is the logged one's: say where it came from
            raise LogError(derived_origin(str(exc), derived)) from None
    else:
        side_notes, derived = (), frozenset()
    outs = [c for c in config.channels if c in ("tau_m", "tau_j") and c in log and not dead_channel(log, c)] + (
        ["enc_err"] if "enc_err" in config.channels and not derived & {"q", "m_pos"} else [])
    if not any(c in log and not dead_channel(log, c) for c in ("tau_m", "tau_j")):
        raise LogError(f"{src}: the replay needs a measured torque: channel 'tau_m' (current sensing) or 'tau_j' "
                       "(joint torque) is missing" + (" or holds one value for the whole log" if any(
                           c in log for c in ("tau_m", "tau_j")) else ""))
    D = log.num_joints
    M = params.joints_per_leg
    if D % M:
        raise LogError(f"{src}: {D} joints do not fit robot {params.robot!r} with {M} joints per leg")
    if log.num_samples < 50:
        raise LogError(f"{src}: {log.num_samples} samples are too few for a replay (need >= 50)")
    dt = 1.0 / log.rate_hz
    n = round(_sensor_delay(log, config) / dt)
    elastic = _elastic(log, config)
    raw = {k: log[k] for k in ("q", "qd", "m_pos", "tau_cmd")}
    view = CTRL_Q in log and CTRL_QD in log  # a simulated rollout: the controller's own view is in the log
    if view:
        raw["q"], raw["qd"] = log[CTRL_Q], log[CTRL_QD]
        if config.velocity is None:
            config = replace(config, velocity="logged")
    elif config.velocity is None:
        config = replace(config, velocity="offline")
    warnings = ([note] if note else []) + list(side_notes) + list(cleaned.notes) + ([f"{src}: {repeats} repeated sample(s) (the time and every value of the "
                                            "sample before) left out"] if repeats else [])
    warnings += unit_warnings(log, params, raw, src) + velocity_warnings(log, src, derived)
    if "tau_j" not in log:
        warnings.append(f"{src}: no joint-torque channel (tau_j): a torque lost on the joint side (joint friction, "
                        "a dead zone, a torque periodic in the joint angle) does not change the motor torque tau_m "
                        "that this replay compares; it shows in the motion (workbench.py compare --backend newton, "
                        "on a log with the base states)")
    tau_m_raw = log["tau_m"] if "tau_m" in log else np.clip(raw["tau_cmd"], -params.peak_torque.max(),
                                                             params.peak_torque.max())
    tau_prev = np.vstack([tau_m_raw[:1], tau_m_raw[:-1]])
    spec = workbench_spec(params, log.joint_names, elastic)
    bound = controller_bound(spec, raw["q"], raw["qd"], raw["m_pos"], tau_prev, config.clip_mode)
    q_meas = _shift_back(raw["q"], n)
    qd_meas = _shift_back(raw["qd"], n)
    q, qd = state_estimate(q_meas, qd_meas, dt, config)
    if view and "tau_m_bound" in log:  # the controller's own clip interval (symmetric if the log has no lower end)
        clip = log["tau_m_bound"]
        clip_lo = log["tau_m_bound_lo"] if "tau_m_bound_lo" in log else -clip
    else:
        clip, clip_lo = bound["tau_m_bound"], bound["tau_m_bound_lo"]
    inputs = ChainInputs.build(spec, tau_cmd=raw["tau_cmd"], bound=clip, q=q, qd=qd, dt=dt,
                               joint_names=log.joint_names, elastic=elastic, encoder_torque=config.encoder_torque,
                               tau_enc=log["x_tau_m_enc"] if "x_tau_m_enc" in log else None, bound_lo=clip_lo)
    measured: dict[str, np.ndarray] = {}
    for c in outs:
        if c == "enc_err":
            m_pos = _shift_back(raw["m_pos"], n)
            measured[c] = m_pos - joint_to_motor_pos(q_meas, A, L)
        else:
            measured[c] = _shift_back(log[c], n)
    flipped = flipped_columns(log, params, raw)
    left_out = {c: dead_columns(log, "m_pos" if c == "enc_err" else c) | flipped.get(c, False) for c in measured}
    T = log.num_samples
    valid = np.ones(T, dtype=bool)
    valid[0] = False
    if n:
        valid[T - n:] = False
    if REPLAY_INVALID in log:
        valid &= log[REPLAY_INVALID][:, 0] < 0.5
    # around a gap or a dropout: half the velocity filter's window before, the settle time after
    before = int(np.ceil(0.5 * config.sg_window_s / dt)) if config.velocity == "offline" else 0
    after = int(np.ceil(config.gap_settle_s / dt))
    gaps = gap_starts(log.time, log.rate_hz)
    if gaps.size:
        cut = _around(gaps, gaps, before, after, T)
        warnings.append(f"{src}: {describe_gaps(log.time, gaps)}: {int((cut & valid).sum())} samples around them "
                        f"left out of the fit (the replay runs across a gap as if the log were contiguous)")
        valid &= ~cut
    if dropped.any():
        rows = np.flatnonzero(dropped)
        cut = _around(rows, rows + 1, before, after, T)
        warnings.append(f"{describe_dropouts(raw_log, dropped, src)}: filled by interpolation for the replay; "
                        f"{int((cut & valid).sum())} samples around them left out of the fit")
        valid &= ~cut
    t = log.time - log.time[0]
    period = max(2, round(1.0 / config.holdout_fraction))
    block = np.floor(t / config.block_s).astype(np.int64)
    held = valid & (block % period == period - 1)
    train = valid & ~held
    if train.sum() < 20 or held.sum() < 20:
        raise LogError(f"{src}: log of {log.duration:.3g} s is too short for a training and a held-out split "
                       f"with {config.block_s:g} s blocks")
    contact = log.channels.get("contact")
    vz = log["base_lin_vel"][:, 2] if "base_lin_vel" in log else None
    phases = phase_labels(contact, vz if contact is not None else np.zeros(T), dt)
    return ReplayData(log=log, params=params, config=config, inputs=inputs, measured=measured, valid=valid,
                      train=train, held=held, phases=phases,
                      bound={k: bound[k] for k in ("tau_m_bound", "tau_m_bound_lo", "tau_j_safe", "tau_j_safe_lo")},
                      delay_samples=n, q_meas=q_meas, qd_meas=qd_meas, warnings=tuple(warnings), left_out=left_out,
                      resolution=output_resolution({"q": raw["q"], "m_pos": raw["m_pos"],
                                                    **{k: log[k] for k in ("tau_m", "tau_j") if k in log}},
                                                   measured, lambda x: joint_to_motor_pos(x, A, L)))


def state_estimate(q_meas: np.ndarray, qd_meas: np.ndarray, dt: float, config: ReplayConfig
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(q, qd) the effects see: as logged, or the offline Savitzky-Golay estimate (see module doc)."""
    if config.velocity != "offline":
        return q_meas, qd_meas
    win = max(SG_ORDER + 2, round(config.sg_window_s / dt) | 1)
    q = savgol_filter(q_meas, win, SG_ORDER, deriv=0, axis=0, mode="interp")
    qd = savgol_filter(q_meas, win, SG_ORDER, deriv=1, delta=dt, axis=0, mode="interp")
    return q, qd


def input_noise(data: ReplayData) -> tuple[np.ndarray, np.ndarray]:
    """Noise scale of the logged joint position and velocity per column (rad, rad/s), from fifth
    differences (the motion barely enters them at a control rate)."""
    v = data.valid
    return robust_sigma(data.q_meas[v], order=5), robust_sigma(data.qd_meas[v], order=5)


def perturbed(data: ReplayData, rng: np.random.Generator, scale: float = 1.0, window: float = 1.0) -> ReplayData:
    """A copy whose physics inputs are re-estimated from the logged q (and qd) plus extra Gaussian
    noise of ``scale`` times their estimated noise (a SIMEX replicate), optionally with the offline
    estimator's window scaled by ``window``; outputs, bound, masks and noise scales are shared."""
    sq, sqd = input_noise(data)
    q_meas = data.q_meas + scale * sq * rng.standard_normal(data.q_meas.shape)
    qd_meas = data.qd_meas + scale * sqd * rng.standard_normal(data.qd_meas.shape)
    cfg = data.config if window == 1.0 else replace(data.config, sg_window_s=data.config.sg_window_s * window)
    q, qd = state_estimate(q_meas, qd_meas, data.inputs.dt, cfg)
    inputs = ChainInputs.build(data.inputs.spec, tau_cmd=data.inputs.tau_cmd, bound=data.inputs.bound, q=q, qd=qd,
                               dt=data.inputs.dt, joint_names=data.joint_names, elastic=data.inputs.elastic,
                               encoder_torque=data.inputs.encoder_torque, tau_enc=data.inputs.tau_enc,
                               bound_lo=data.inputs.bound_lo)
    return replace(data, inputs=inputs, q_meas=q_meas, qd_meas=qd_meas)
