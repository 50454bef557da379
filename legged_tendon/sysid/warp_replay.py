"""Actuator-domain replay of a log on the Warp chain for many candidate parameter sets, batched over windows.

A replay of T samples one after another is T kernel launches of a small chain (C candidates as envs), so on
a GPU it is bound by launch latency, not work. ``WindowedReplay`` cuts the T samples into W windows of
``window`` samples and runs every (window, candidate) pair as one env of a single chain: ``window +
burn_in`` launches of W x C envs replace T launches of C envs. Each window starts ``burn_in`` samples early
(from an empty chain memory and the logged applied torque as the previous torque) and those samples'
outputs are discarded, so the chain's memory (previous torque, effect states such as a delay line) is
rebuilt before the window's own samples. With ``burn_in`` at least as long as the chain's memory the
windows reproduce the sequential replay (``tests/test_warp_replay.py`` holds them to the NumPy backend);
effects with a longer memory (a slow filter, hysteresis) agree only as far as that memory has faded.

Units: q (rad), qd (rad/s), m_pos (rad, motor side), tau_m (N*m, motor side); actions as the chain takes them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import warp as wp

wp.set_module_options({"enable_backward": False})  # no gradients are taken through these kernels


@dataclass(frozen=True)
class ReplayInputs:
    """The log's chain inputs, (T, D) each: joint positions q (rad) and velocities qd (rad/s), the chain's
    action input ``actions`` (for the replay chain of ``sysid.newton.backend.replay_spec``, unit action scale
    around a zero pose: the joint targets in rad for P control, motor torques in N*m for T), measured
    motor positions m_pos (rad) and the logged applied motor torque tau_m (N*m; the previous torque of the
    first sample and of each window's first burn-in sample)."""

    q: np.ndarray
    qd: np.ndarray
    actions: np.ndarray
    m_pos: np.ndarray
    tau_m: np.ndarray

    def __post_init__(self) -> None:
        shapes = {k: np.shape(getattr(self, k)) for k in ("q", "qd", "actions", "m_pos", "tau_m")}
        if len(set(shapes.values())) != 1 or len(shapes["q"]) != 2 or shapes["q"][0] < 1:
            raise ValueError(f"replay inputs: expected equal (T, D) arrays with T >= 1, got {shapes}")

    @classmethod
    def from_log(cls, log: Any) -> ReplayInputs:
        """From a measurement log with channels q, qd, q_target (P control: the actions of the replay
        chain), m_pos and tau_m."""
        return cls(*(np.asarray(log[k], dtype=np.float64) for k in ("q", "qd", "q_target", "m_pos", "tau_m")))

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(np.shape(self.q))


@wp.kernel
def _weighted_sse(rec: wp.array3d(dtype=float), meas: wp.array3d(dtype=float), weight: wp.array3d(dtype=float),
                  burn: wp.array(dtype=int), owned: wp.array(dtype=int), C: int, out: wp.array(dtype=wp.float64)):
    """out[c] += weight (rec - meas)^2 over the owned samples of every window; rec (steps, W*C, D), meas and
    weight (steps, W, D) in the window's own step order."""
    t, e, d = wp.tid()
    w = e // C
    k = t - burn[w]
    if k >= 0 and k < owned[w]:
        r = rec[t, e, d] - meas[t, w, d]
        wp.atomic_add(out, e - w * C, wp.float64(weight[t, w, d] * r * r))


@wp.kernel
def _gather_owned(rec: wp.array3d(dtype=float), start: wp.array(dtype=int), window: int, C: int,
                  out: wp.array3d(dtype=wp.float64)):
    """out[s, c] = rec[s - start[w], w*C + c] for sample s of window w = s // window: the owned samples in log
    order, (T, C, D) float64."""
    s, c, d = wp.tid()
    w = s // window
    out[s, c, d] = wp.float64(rec[s - start[w], w * C + c, d])


def window_plan(T: int, window: int, burn_in: int) -> tuple[np.ndarray, np.ndarray]:
    """(first sample run, burn-in length) per window, (W,) each: window w owns samples [w*window,
    (w+1)*window) and starts at max(0, w*window - burn_in)."""
    if window < 1 or burn_in < 0:
        raise ValueError(f"window must be >= 1 sample and burn_in >= 0, got window={window}, burn_in={burn_in}")
    own = np.arange(0, T, window)
    start = np.maximum(own - burn_in, 0)
    return start, own - start


class WindowedReplay:
    """Replay ``inputs`` for C candidates with windows (see the module doc); ``__call__`` gives the applied
    motor torque tau_m, (T, C, D) N*m; ``cost`` its weighted squared error against a measured tau_m per
    candidate, (C,), reduced on the device (for grid searches: C numbers cross to the host, not T x C x D).

    Args:
        spec: the actuator spec (effects included) of the model being replayed.
        inputs: the log's chain inputs.
        candidates: C, the number of parameter sets.
        window: samples per window (each window's own outputs).
        burn_in: samples each window runs before its own (outputs discarded).
        device: Warp device.
        graph: capture the launches as one graph (Warp's ScopedCapture) and replay it.
        dt: chain step, s (the log's sample period: one chain evaluation per sample).
    """

    def __init__(self, spec: Any, inputs: ReplayInputs, candidates: int, window: int = 25, burn_in: int = 5,
                 device: Any = None, graph: bool = True, dt: float = 0.02):
        from legged_tendon.actuator.warp_chain import WarpChain

        T, D = inputs.shape
        if candidates < 1:
            raise ValueError(f"candidates: expected >= 1, got {candidates}")
        if D != spec.D:
            raise ValueError(f"replay inputs: {D} joints, the actuator spec has {spec.D}")
        self.T, self.D, self.C = T, D, int(candidates)
        self.start, self.burn = window_plan(T, window, burn_in)
        self.W = self.start.size
        self.steps = int(min(window + burn_in, T))  # launches per replay
        self.device = dev = wp.get_device(device)
        self.chain = WarpChain(spec, self.W * self.C, dev, dt=dt)
        idx = np.minimum(self.start[None, :] + np.arange(self.steps)[:, None], T - 1)  # (steps, W) sample index

        def per_env(a: np.ndarray) -> wp.array:  # (T, D) -> (steps, W*C, D): window-major, candidates inside
            x = np.repeat(a[idx], self.C, axis=1)
            return wp.array(np.ascontiguousarray(x, dtype=np.float32), dtype=float, device=dev)

        self._q, self._qd = per_env(inputs.q), per_env(inputs.qd)
        self._act, self._mm = per_env(inputs.actions), per_env(inputs.m_pos)
        prev = inputs.tau_m[np.maximum(self.start - 1, 0)]  # the torque before each window's first sample
        prev[self.start == 0] = inputs.tau_m[0]
        self._tau0 = wp.array(np.repeat(prev, self.C, axis=0).astype(np.float32), dtype=float, device=dev)
        self._rec = wp.zeros((self.steps, self.W * self.C, D), dtype=float, device=dev)
        self._jf = wp.zeros((self.W * self.C, D), dtype=float, device=dev)
        self._graph = None
        self._use_graph = bool(graph)
        self._window = int(window)
        self._start_dev = wp.array(self.start.astype(np.int32), dtype=int, device=dev)
        self._out: wp.array | None = None  # (T, C, D) float64, allocated by the first __call__
        self._idx = idx
        self._burn_dev = wp.array(self.burn.astype(np.int32), dtype=int, device=dev)
        own_start = self.start + self.burn
        self._owned = wp.array(np.minimum(window, T - own_start).astype(np.int32), dtype=int, device=dev)
        self._target: tuple[wp.array, wp.array] | None = None
        self._sse = wp.zeros(self.C, dtype=wp.float64, device=dev)

    def set_candidates(self, strength: np.ndarray | None = None, theta: np.ndarray | None = None) -> None:
        """Per-candidate parameters: motor strength (C, D) and/or effect parameters theta (C, S, P) in the
        chain's layout (``WarpChain.theta``); every window gets the same C sets."""
        rep = lambda a: None if a is None else np.tile(np.asarray(a, dtype=np.float64),
                                                       (self.W,) + (1,) * (np.ndim(a) - 1))
        if strength is not None and np.shape(strength) != (self.C, self.D):
            raise ValueError(f"strength: expected shape {(self.C, self.D)}, got {np.shape(strength)}")
        if theta is not None and np.shape(theta)[0] != self.C:
            raise ValueError(f"theta: expected {self.C} candidate rows, got shape {np.shape(theta)}")
        self.chain.set_env_params(strength=rep(strength), theta=rep(theta))

    def _launches(self) -> None:
        ch = self.chain
        ch.reset()
        wp.copy(ch.tau_prev, self._tau0)
        for t in range(self.steps):
            ch.step(self._q[t], self._qd[t], self._act[t], self._jf, m_meas=self._mm[t])
            wp.copy(self._rec[t], ch.buffers["tau_m_meas"])  # what the current sensor sees (output "tau_m")

    def run(self) -> None:
        """Run the replay on the device (no host transfer); with ``graph`` the first call captures it."""
        if self._use_graph and self._graph is None:
            self._launches()  # compile outside the capture
            with wp.ScopedCapture(device=self.device) as cap:
                self._launches()
            self._graph = cap.graph
        if self._graph is not None:
            wp.capture_launch(self._graph)
        else:
            self._launches()

    def set_target(self, measured: np.ndarray, weight: np.ndarray | None = None) -> None:
        """The measured tau_m (T, D) N*m and per-sample weights (T, D) 1/(N*m)^2 (default 1; 0 leaves a sample
        out, as does a non-finite measurement) that :meth:`cost` compares the replay with, copied to the device
        once."""
        m = np.asarray(measured, dtype=np.float64)
        if m.shape != (self.T, self.D):
            raise ValueError(f"measured: expected shape {(self.T, self.D)}, got {m.shape}")
        wgt = np.ones_like(m) if weight is None else np.asarray(weight, dtype=np.float64)
        if wgt.shape != m.shape or not np.all(np.isfinite(wgt)) or np.any(wgt < 0):
            raise ValueError(f"weight: expected finite values >= 0 of shape {m.shape}")
        per_window = lambda a: wp.array(np.ascontiguousarray(a[self._idx], dtype=np.float32), dtype=float,
                                        device=self.device)  # (steps, W, D)
        wgt = np.where(np.isfinite(m), wgt, 0.0)  # a missing measurement counts nowhere
        self._target = (per_window(np.nan_to_num(m)), per_window(wgt))

    def cost(self) -> np.ndarray:
        """Weighted sum of squared tau_m errors per candidate, (C,) (N*m)^2 x weight, over the owned samples,
        reduced on the device: only C numbers come back to the host (:meth:`set_target` first)."""
        if self._target is None:
            raise ValueError("cost: call set_target(measured, weight) first")
        self.run()
        self._sse.zero_()
        meas, wgt = self._target
        wp.launch(_weighted_sse, dim=(self.steps, self.W * self.C, self.D), device=self.device,
                  inputs=[self._rec, meas, wgt, self._burn_dev, self._owned, self.C, self._sse])
        return self._sse.numpy()

    def __call__(self) -> np.ndarray:
        """Applied motor torque, (T, C, D) N*m (the owned samples gathered in log order on the device, one copy
        to the host)."""
        self.run()
        if self._out is None:
            self._out = wp.zeros((self.T, self.C, self.D), dtype=wp.float64, device=self.device)
        wp.launch(_gather_owned, dim=(self.T, self.C, self.D), device=self.device,
                  inputs=[self._rec, self._start_dev, self._window, self.C, self._out])
        return self._out.numpy()
