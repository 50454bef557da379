"""Step two environments side by side and report where their observations, rewards and dones differ.

Used to check that an optimised step (post-physics CUDA graph, ``torch.compile``) computes what the
plain eager step computes. Both envs are built from the same task, overrides and seed, so they start
identical; nothing is snapshotted or restored (a snapshot that misses a buffer - the random pool, the
action delays - shows up as a difference that is not there).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch


@dataclass
class StepDiff:
    """Largest absolute differences over the compared steps."""

    steps: int
    obs: float = 0.0                      # max |obs_a - obs_b| over both groups
    reward: float = 0.0                   # max |rew_a - rew_b|
    dones: int = 0                        # env-steps whose done flags differ
    resets: int = 0                       # env-steps that reset (in env a), so the reset path was exercised
    per_term: dict[str, float] = field(default_factory=dict)  # critic observation term -> max |diff|
    first_step: dict[str, int] = field(default_factory=dict)  # term -> first step (1-based) where it differed

    def ok(self, tol: float) -> bool:
        return self.obs <= tol and self.reward <= tol and self.dones == 0

    def format(self) -> str:
        terms = " ".join(f"{k}={v:.1e}" for k, v in self.per_term.items())
        first = ", ".join(f"{k} at step {s}" for k, s in self.first_step.items())
        return (f"{self.steps} steps, {self.resets} env resets: max |obs diff| {self.obs:.2e}, |reward diff| "
                f"{self.reward:.2e}, done mismatches {self.dones}\n  critic terms: {terms}"
                + (f"\n  first differences: {first}" if first else ""))


def term_slices(env, group: str = "critic") -> dict[str, slice]:
    """Column slice of every observation term of ``group`` in the env's observation buffer."""
    out, i = {}, 0
    for name in getattr(env.cfg.observations, group):
        w = int(getattr(env, f"_obs_{name}")().shape[1])
        out[name] = slice(i, i + w)
        i += w
    return out


@torch.no_grad()
def compare_envs(env_a, env_b, steps: int = 20, seed: int = 0, action_std: float = 0.5,
                 near_timeout: bool = True, tol: float = 0.0) -> StepDiff:
    """Step ``env_a`` and ``env_b`` with the same random actions and compare after every step.

    ``near_timeout`` sets both envs' episode counters close to the time limit (as rsl_rl's random
    initial episode lengths do) so that resets happen inside the window. ``tol`` only decides which
    term differences count as a first difference."""
    if env_a.num_envs != env_b.num_envs or env_a.num_actions != env_b.num_actions:
        raise ValueError("compare_envs: the two envs differ in size")
    n, dev = env_a.num_envs, env_a.device
    g = torch.Generator(device="cpu").manual_seed(seed)
    if near_timeout:
        lens = torch.randint(max(env_a.max_episode_length - steps, 0), env_a.max_episode_length, (n,), generator=g)
        env_a.episode_length_buf = lens.to(dev)
        env_b.episode_length_buf = lens.to(dev)
    sl = term_slices(env_a)
    d = StepDiff(steps, per_term={k: 0.0 for k in sl})
    for k in range(1, steps + 1):
        a = (action_std * torch.randn(n, env_a.num_actions, generator=g)).to(dev)
        oa, ra, da, _ = env_a.step(a)
        ob, rb, db, _ = env_b.step(a)
        for grp in ("policy", "critic"):
            d.obs = max(d.obs, float((oa[grp] - ob[grp]).abs().max()))
        d.reward = max(d.reward, float((ra - rb).abs().max()))
        d.dones += int((da != db).sum())
        d.resets += int(da.sum())
        diff = (oa["critic"] - ob["critic"]).abs()
        for name, s in sl.items():
            v = float(diff[:, s].max())
            d.per_term[name] = max(d.per_term[name], v)
            if v > tol and name not in d.first_step:
                d.first_step[name] = k
    return d


def pair_overrides(pair: str, graph: bool, compile_post: bool | str) -> tuple[dict, dict]:
    """Env overrides (fast, reference) of a check pair.

    ``"optimised"``: with a post-physics graph, the same env without it (the same compile setting, so the
    capture alone is compared and must agree to rounding); without a graph, the compiled step against
    the plain eager one. ``"eager"``: two plain eager envs (the run-to-run floor)."""
    plain = {"sim.graph_post_physics": False, "sim.compile_post_physics": False}
    if pair == "eager":
        return dict(plain), dict(plain)
    if pair != "optimised":
        raise ValueError(f"pair: expected 'optimised' or 'eager', got {pair!r}")
    fast = {"sim.graph_post_physics": graph, "sim.compile_post_physics": compile_post}
    ref = {"sim.graph_post_physics": False, "sim.compile_post_physics": compile_post if graph else False}
    return fast, ref


def default_tol(graph: bool, compiled: bool) -> float:
    """Allowed max |difference| of a check pair: 1e-5 where both envs run the same kernels (graph vs no
    graph), 1e-3 for compiled vs eager (fused kernels round differently; contacts amplify it)."""
    return 1e-3 if compiled and not graph else 1e-5


def _arrays_of(obj, prefix: str, out: dict, depth: int = 0) -> None:
    """Collect torch tensors and Warp arrays reachable as attributes (one level into dicts)."""
    import warp as wp

    items = vars(obj).items() if hasattr(obj, "__dict__") else ()
    for name, v in items:
        key = f"{prefix}{name}"
        if isinstance(v, torch.Tensor):
            out[key] = v
        elif isinstance(v, wp.array):
            out[key] = v
        elif isinstance(v, dict) and depth == 0:
            for k2, v2 in v.items():
                if isinstance(v2, (torch.Tensor, wp.array)):
                    out[f"{key}[{k2}]"] = v2


def state_arrays(env) -> dict:
    """Every device array of the env that a step reads or writes: the env's own tensors, the actuator
    chain, the Newton state and control, and the solver's internal data (MuJoCo-Warp ``mjw_data``)."""
    out: dict = {}
    _arrays_of(env, "env.", out)
    _arrays_of(env.chain, "chain.", out)
    w = env.worlds
    _arrays_of(w.state, "state.", out)
    _arrays_of(w.control, "control.", out)
    data = getattr(w.solver, "mjw_data", None)
    if data is not None:
        _arrays_of(data, "mjw_data.", out)
    return out


def state_diff(env_a, env_b, top: int = 12) -> list[tuple[str, float]]:
    """(name, max |a - b|) of the device arrays that differ between two envs, largest first."""
    import numpy as np
    import warp as wp

    a, b = state_arrays(env_a), state_arrays(env_b)
    rows = []
    for name in sorted(set(a) & set(b)):
        x, y = a[name], b[name]
        xa = x.detach().cpu().numpy() if isinstance(x, torch.Tensor) else x.numpy() if isinstance(x, wp.array) else None
        ya = y.detach().cpu().numpy() if isinstance(y, torch.Tensor) else y.numpy() if isinstance(y, wp.array) else None
        if xa is None or ya is None or xa.shape != ya.shape or xa.dtype.kind not in "fiub":
            continue
        xa, ya = xa.astype(np.float64), ya.astype(np.float64)
        both_nan = np.isnan(xa) & np.isnan(ya)
        d = np.where(both_nan, 0.0, np.abs(xa - ya))
        m = float(np.nanmax(d)) if d.size else 0.0
        if m > 0 or np.isnan(m):
            rows.append((name, m))
    rows.sort(key=lambda r: -r[1] if r[1] == r[1] else -np.inf)
    return rows[:top] if top else rows
