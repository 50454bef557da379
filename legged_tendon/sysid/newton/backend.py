"""Whole-robot compare in Newton by k-step multiple shooting (a ``Backend`` for ``compare``).

The log is cut into windows of k samples. Window w starts at sample s_w = w k from the *measured*
state (base pose and velocities, joint angles and velocities, and the chain's previous applied motor
torque = the logged tau_m) and replays the logged commands through the same actuator chain the
simulator uses (``actuator.warp_chain.WarpChain``, effects included) and Newton's physics for k samples, predicting
samples s_w + 1 ... s_w + k; the next window restarts from the measurement at s_w + k. Every
(window, candidate parameter set) pair is one Newton world, all of them in one batch of parallel
worlds (GPU when present, CPU otherwise), so C candidates cost one replay of C x W worlds.

* **Commands.** P mode (the task's ``control.control_type``): the logged joint targets ``q_target``
  through the motor-space PD with the task's gains (``control.stiffness`` / ``damping``); T mode: the
  logged motor torques ``tau_cmd``. The chain's model, clip mode, encoder convention and motor-error
  switch come from the task config (``meta["task"]`` of the log, else ``ShootingConfig.task``).
* **Timing.** ``command_timing="end"``: row t holds the command applied during the interval that
  ends at sample t (what ``rl.rollout.record`` writes: state after the control step, command of that
  step); ``"start"``: the command of row t is applied from sample t on (a controller logging at its
  tick). Default: the log's ``conventions["command_timing"]``, else "end" for ``source == "play"`` logs
  and "start" otherwise.
* **Rate.** Sample period dt = 1 / rate_hz; physics substeps = round(dt / physics_dt) (physics_dt:
  the task's ``sim.physics_dt`` unless given).
* **Outputs.** Joints: q (rad), qd (rad/s). Base: base_pos (m), base_rpy (roll, pitch, yaw, rad; the
  prediction unwrapped next to the measurement), base_lin_vel (m/s), base_ang_vel (rad/s), world frame.
* **Splits and phases** as the actuator replay: ``block_s`` blocks, every round(1/holdout_fraction)-th
  held out; phases from ``contact`` and ``base_lin_vel``. Sample 0 is the measurement itself (horizon
  0) and in neither split; a later window start s_w is the previous window's prediction at horizon k.
* **Chain memory.** The previous applied motor torque at a window start is the logged ``tau_m``
  (zeros if the log has none).
"""

from __future__ import annotations

import time as _time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from legged_tendon.actuator.spec import ActuatorSpec
from legged_tendon.assets.actuator_params import ActuatorParams
from legged_tendon.envs.base.config import resolve
from legged_tendon.envs.base.setup import RobotSetup
from legged_tendon.envs.registry import get_task
from legged_tendon.measurements import Log, LogError, validate_log
from legged_tendon.measurements.clean import clean_log
from legged_tendon.measurements.gaps import gaps_before
from legged_tendon.measurements.joint_order import to_robot_order
from legged_tendon.sim.world import SimSettings
from legged_tendon.sysid.compare import compare_prediction
from legged_tendon.sysid.newton.candidates import CandidateScores, candidate_spec, normalise_candidate, world_params
from legged_tendon.sysid.newton.result import ShootingResult, block_split, prediction_channels, quat_to_rpy
from legged_tendon.sysid.newton.shooting import ShootingEngine
from legged_tendon.sysid.phases import phase_labels
from legged_tendon.sysid.replay import Prediction

BASE_CHANNELS = ("base_pos", "base_quat", "base_lin_vel", "base_ang_vel")
STATE_CHANNELS = ("q", "qd") + BASE_CHANNELS
COMMAND = {"P": "q_target", "T": "tau_cmd"}
TIMINGS = ("end", "start")
JOINT_CHANNELS = ("q", "qd")
__all__ = ["NewtonBackend", "ShootingConfig", "ShootingResult", "compare_whole_robot", "evaluate_candidates",
           "quat_to_rpy", "task_setup"]


@dataclass(frozen=True)
class ShootingConfig:
    """How a log is replayed by multiple shooting.

    Attributes:
        k: samples per window (>= 1).
        task: task whose config gives the chain and physics settings (None: the log's
            ``meta["task"]``, else "biped_jump").
        control_type: "P" or "T" (None: the task's).
        command_timing: "end" or "start" (None: see the module doc).
        physics_dt: physics substep, s (None: the task's ``sim.physics_dt``).
        holdout_fraction: share of blocks held out (0 < f <= 0.5).
        block_s: block length of the split, s.
        device: Warp device (None: "cuda:0" when a GPU is present, else "cpu").
        max_worlds: most worlds in one batch (more pairs run in several batches).
        use_graph: replay the control step from a captured graph.
        cost_channels: channels of the candidate cost (subset of q, qd).
    """

    k: int = 20
    task: str | None = None
    control_type: str | None = None
    command_timing: str | None = None
    physics_dt: float | None = None
    holdout_fraction: float = 1.0 / 3.0
    block_s: float = 0.25
    device: str | None = None
    max_worlds: int = 4096
    use_graph: bool = True
    cost_channels: tuple[str, ...] = ("q", "qd")

    def __post_init__(self) -> None:
        if isinstance(self.k, bool) or not isinstance(self.k, (int, np.integer)) or self.k < 1:
            raise ValueError(f"k: expected an integer >= 1 (samples per window), got {self.k!r}")
        if self.control_type is not None and self.control_type not in COMMAND:
            raise ValueError(f"control_type: expected 'P' or 'T', got {self.control_type!r}")
        if self.command_timing is not None and self.command_timing not in TIMINGS:
            raise ValueError(f"command_timing: expected one of {TIMINGS}, got {self.command_timing!r}")
        if self.physics_dt is not None and not self.physics_dt > 0:
            raise ValueError(f"physics_dt: expected > 0 s, got {self.physics_dt}")
        if not 0 < self.holdout_fraction <= 0.5:
            raise ValueError(f"holdout_fraction: expected 0 < f <= 0.5, got {self.holdout_fraction}")
        if not self.block_s > 0:
            raise ValueError(f"block_s: expected > 0 s, got {self.block_s}")
        if self.max_worlds < 1:
            raise ValueError(f"max_worlds: expected >= 1, got {self.max_worlds}")
        bad = [c for c in self.cost_channels if c not in JOINT_CHANNELS]
        if bad or not self.cost_channels:
            raise ValueError(f"cost_channels: expected a non-empty subset of {JOINT_CHANNELS}, got {self.cost_channels}")


def default_device() -> str:
    """"cuda:0" when Warp sees a GPU, else "cpu"."""
    import warp as wp

    return "cuda:0" if wp.is_cuda_available() else "cpu"


# ------------------------------------------------------------------------------------------ task set-up
def task_setup(task: str, params: ActuatorParams | None = None) -> RobotSetup:
    """The task's robot set-up (no simulator is built), the same the env uses; ``params`` replaces the actuator
    file's contents (their ``[[effects]]`` included)."""
    setup = RobotSetup.from_cfg(resolve(get_task(task).env_cfg))
    if params is None:
        return setup
    spec = ActuatorSpec.build(params, setup.spec.use, setup.spec.num_legs, setup.joint_names)
    return replace(setup, actuator_params=params, spec=spec)


def replay_spec(setup: RobotSetup, control_type: str) -> ActuatorSpec:
    """The chain the replay runs: the task's, taking logged commands (P: joint targets in rad, T: motor torques
    in N*m) with action scale 1 around a zero default pose."""
    u = setup.spec.use
    M = setup.spec.M
    use = replace(u, control_type=control_type, action_scale=(1.0,) * M, default_q=(0.0,) * M)
    return ActuatorSpec.build(setup.actuator_params, use, setup.spec.num_legs, setup.joint_names,
                              effects=setup.spec.effects)


def command_timing(log: Log, cfg: ShootingConfig) -> str:
    """The command timing of a log (see the module doc)."""
    if cfg.command_timing is not None:
        return cfg.command_timing
    conv = (log.meta.get("conventions") or {}).get("command_timing")
    if conv is not None:
        if conv not in TIMINGS:
            raise LogError(f"metadata conventions.command_timing must be one of {TIMINGS}, got {conv!r}")
        return conv
    return "end" if log.meta.get("source") == "play" else "start"


# ------------------------------------------------------------------------------------------ backend
class NewtonBackend:
    """Whole-robot k-step multiple shooting in Newton; ``predict`` gives the joint Prediction.

    Args:
        candidates: parameter dicts (see ``sysid.newton.candidates``); None = the nominal model only.
        config: shooting configuration.
        params: actuator parameters (None: the task robot's actuators.toml).
        select: which candidate ``predict`` returns: "best" (lowest *training* cost; the held-out
            fit then stays an honest check) or "first".
        engine_cache: dict shared between backends to reuse a built simulator (building one costs
            seconds; it is reused while robot, chain settings, rate and world count match).
    """

    name = "newton"

    def __init__(self, candidates: Sequence[Mapping] | None = None, config: ShootingConfig | None = None,
                 params: ActuatorParams | None = None, select: str = "best", engine_cache: dict | None = None):
        self.candidates = [dict(c) for c in (candidates if candidates is not None else [{}])]
        if not self.candidates:
            raise ValueError("candidates: expected at least one parameter set")
        if select not in ("best", "first"):
            raise ValueError(f"select: expected 'best' or 'first', got {select!r}")
        self.config = config or ShootingConfig()
        self.params = params
        self.select = select
        self._engines: dict[tuple, Any] = {} if engine_cache is None else engine_cache
        self._last: tuple[Log, ShootingConfig, ShootingResult] | None = None

    # -------------------------------------------------------------- protocol
    def predict(self, log: Log) -> Prediction:
        """Joint channels (q, qd) of the selected candidate."""
        return self.result(log).prediction(self._selected(self.result(log)), "joints")

    def predict_base(self, log: Log) -> Prediction:
        """Base channels of the selected candidate."""
        return self.result(log).prediction(self._selected(self.result(log)), "base")

    def _selected(self, res: ShootingResult) -> int:
        return 0 if self.select == "first" else int(np.argmin(res.cost("train")))

    def result(self, log: Log, source: str = "") -> ShootingResult:
        """The replay of ``log`` for every candidate (cached for the last log object and configuration)."""
        if self._last is not None and self._last[0] is log and self._last[1] == self.config:
            return self._last[2]
        res = self.run(log, source)
        self._last = (log, self.config, res)
        return res

    # -------------------------------------------------------------- replay
    def run(self, log: Log, source: str = "") -> ShootingResult:
        """Replay ``log`` by multiple shooting for every candidate.

        Raises:
            LogError: the log lacks a needed channel or does not fit the robot.
            ValueError: k does not fit the log, or a candidate is invalid.
        """
        cfg = self.config
        src = source or str(log.meta.get("source", "log"))
        task = cfg.task or (log.meta.get("task") if isinstance(log.meta.get("task"), str) else None) or "biped_jump"
        setup = task_setup(task, self.params)
        ctype = cfg.control_type or setup.spec.use.control_type
        cmd_name = COMMAND[ctype]
        needed = list(STATE_CHANNELS) + [cmd_name]
        missing = [c for c in needed if c not in log]
        if missing:  # named against the whole log (the subset below would hide what it does have)
            raise LogError(f"{src}: the Newton replay needs {', '.join(repr(c) for c in missing)} (the whole robot's "
                           f"state at every sample; log has: {', '.join(log.channels)})")
        # NaN/inf samples (dropouts) are filled; a window's predictions across one are dropped below
        cleaned = clean_log(log.subset([c for c in needed + ["tau_m", "contact"] if c in log]), src)
        log, dropped = cleaned.log, cleaned.dropped  # spikes count as dropouts
        # only the channels the replay reads are checked (a T-mode rollout's q_target is not a target)
        validate_log(log, required=needed, source=src)
        # columns by joint name in the model's order; names that are not the model's are an error
        log, _ = to_robot_order(log, setup.joint_names, len(setup.joint_names), source=src, strict=True)
        T, k = log.num_samples, int(cfg.k)
        if k > T - 1:
            raise ValueError(f"k: {k} samples per window do not fit a log of {T} samples (need k <= {T - 1})")
        dt = 1.0 / log.rate_hz
        substeps = max(1, round(dt / (cfg.physics_dt or setup.physics_dt)))
        timing = command_timing(log, cfg)
        D = len(setup.joint_names)
        spec = candidate_spec(replay_spec(setup, ctype), self.candidates)
        cands = [normalise_candidate(c, spec) for c in self.candidates]
        C = len(cands)
        # windows, their commands and start states
        starts = np.arange(0, T - 1, k)
        W = starts.size
        horizon = np.zeros(T, dtype=np.int64)
        # a prediction after a gap or a dropout in its own window (or from a filled start state) is dropped
        gap_count = gaps_before(log.time, log.rate_hz) + np.cumsum(dropped)
        for s in starts:
            h = np.arange(1, min(k, T - 1 - s) + 1)
            horizon[s + h] = np.where((gap_count[s + h] == gap_count[s]) & ~dropped[s], h, 0)
        train, held = block_split(log.time, horizon >= 1, cfg.block_s, cfg.holdout_fraction)
        if train.sum() < 10 or held.sum() < 10:
            raise LogError(f"{src}: log of {log.duration:.3g} s is too short for a training and a held-out split "
                           f"with {cfg.block_s:g} s blocks")
        phases = phase_labels(log.channels.get("contact"), log["base_lin_vel"][:, 2], dt)
        lead = 1 if timing == "end" else 0
        rows = np.minimum(starts[:, None] + np.arange(k)[None, :] + lead, T - 1)      # (W, k)
        prev_rows = starts if timing == "end" else np.maximum(starts - 1, 0)
        full_q = np.hstack([log["base_pos"], log["base_quat"], log["q"]])
        full_qd = np.hstack([log["base_lin_vel"], log["base_ang_vel"], log["qd"]])
        cmd = log[cmd_name]
        tau_prev = log["tau_m"] if "tau_m" in log else np.zeros((T, D))
        # all (candidate, window) pairs, candidate-major, in batches of at most max_worlds worlds
        pairs = np.stack(np.meshgrid(np.arange(C), np.arange(W), indexing="ij"), -1).reshape(-1, 2)
        n_eng = min(len(pairs), cfg.max_worlds)
        engine = self._engine(task, setup, spec, dt, substeps, n_eng)
        t0 = _time.perf_counter()
        traj_q = np.empty((len(pairs), k + 1, full_q.shape[1]))
        traj_qd = np.empty((len(pairs), k + 1, full_qd.shape[1]))
        for b0 in range(0, len(pairs), n_eng):
            idx = np.arange(b0, min(b0 + n_eng, len(pairs)))
            pad = np.r_[idx, np.full(n_eng - idx.size, idx[0], dtype=np.int64)]
            p = pairs[pad]
            wins = p[:, 1]
            engine.set_params(world_params(cands, p))
            tq, tqd = engine.run(full_q[starts[wins]], full_qd[starts[wins]], tau_prev[prev_rows[wins]],
                                 np.transpose(cmd[rows[wins]], (1, 0, 2)))
            traj_q[idx] = np.transpose(tq, (1, 0, 2))[: idx.size]
            traj_qd[idx] = np.transpose(tqd, (1, 0, 2))[: idx.size]
        wall = _time.perf_counter() - t0
        wq = traj_q.reshape(C, W, k + 1, -1)
        wqd = traj_qd.reshape(C, W, k + 1, -1)
        # samples: row 0 = the measurement, row s_w + h (h = 1..k) = window w at horizon h
        pred_q = np.repeat(full_q[None], C, axis=0)
        pred_qd = np.repeat(full_qd[None], C, axis=0)
        for w, s in enumerate(starts):
            h = np.arange(1, min(k, T - 1 - s) + 1)
            pred_q[:, s + h] = wq[:, w, h]
            pred_qd[:, s + h] = wqd[:, w, h]
        measured, predicted = prediction_channels(full_q, full_qd, pred_q, pred_qd)
        return ShootingResult(candidates=[dict(c) for c in self.candidates], k=k, window_starts=starts,
                              horizon=horizon, time=log.time.copy(), joint_names=tuple(log.joint_names),
                              measured=measured, predicted=predicted, windows_q=wq, windows_qd=wqd,
                              splits={"train": train, "held": held}, phases=phases, wall_s=wall,
                              command_timing=timing, control_type=ctype, substeps=substeps,
                              cost_channels=tuple(cfg.cost_channels))

    def _engine(self, task: str, setup: RobotSetup, spec: ActuatorSpec, dt: float, substeps: int, n: int):
        sim = resolve(get_task(task).env_cfg).sim
        settings = SimSettings(control_dt=dt, substeps=substeps, solver=sim.solver, iterations=int(sim.iterations),
                               ls_iterations=int(sim.ls_iterations), njmax=int(sim.njmax), nconmax=int(sim.nconmax),
                               cone=sim.cone)
        layout = tuple((i.name, i.joint) for i in spec.effects)
        key = (task, self.params is None, spec.use, layout, settings, n, self.config.device, self.config.use_graph)
        cached = self._engines.get(key)
        if cached is None or (self.params is not None and cached[0] is not self.params):
            self._engines.clear()  # one engine at a time: each holds a full Newton model
            engine = ShootingEngine(setup.mjcf_path, setup.default_q, setup.base_height, spec, settings, n,
                                    device=self.config.device or default_device(), use_graph=self.config.use_graph)
            cached = self._engines[key] = (self.params, engine)
        return cached[1]


def evaluate_candidates(log: Log, candidates: Sequence[Mapping], config: ShootingConfig | None = None,
                        params: ActuatorParams | None = None, engine_cache: dict | None = None) -> CandidateScores:
    """Training and held-out cost of every candidate on ``log`` (one batched replay): a coarse fit.
    ``CandidateScores.ranking()`` orders them by held-out cost."""
    return NewtonBackend(candidates, config, params, engine_cache=engine_cache).run(log).scores()


def compare_whole_robot(log: Log, backend: NewtonBackend):
    """(joints, base) CompareResults of the backend's selected candidate."""
    return compare_prediction(backend.predict(log)), compare_prediction(backend.predict_base(log))
