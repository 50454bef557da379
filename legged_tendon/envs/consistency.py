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
