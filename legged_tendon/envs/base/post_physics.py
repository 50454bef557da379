"""How the env runs its post-physics step: eagerly, torch.compile'd, and/or captured as a torch CUDA graph.

The post-physics step is three parts (see ``LeggedRobot._post_physics``): a torch part (state,
terminations, rewards, episode bookkeeping, the torch side of resets), the Warp resets (solver buffers,
forward kinematics, the actuator chain's memory) and the observations (torch). ``sim.compile_post_physics``
fuses the two torch parts into a few kernels (``torch.compile``); ``sim.graph_post_physics`` captures the
whole step (or, with ``sim.graph_warp_resets`` False, the two torch parts around eager Warp resets) as torch
CUDA graphs. Warm-up runs are undone by restoring the env's state afterwards.
"""

from __future__ import annotations

from typing import Any

import torch

from legged_tendon.envs.base.config import ConfigError


class PostPhysics:
    """Runner of an env's post-physics step (``run``)."""

    def __init__(self, env: Any):
        self.env = env
        self.torch_fn, self.obs_fn = env._post_torch, env._post_obs
        self.compiled = False
        self.graph: Any = None
        self.parts: tuple[Any, Any] | None = None

    def setup(self) -> None:
        """Compile and/or capture as the config asks (call once the env is built and reset)."""
        env = self.env
        sim = env.cfg.sim
        want_graph = env.wp_device.is_cuda and bool(sim.graph_post_physics)
        comp = sim.compile_post_physics
        if comp not in (True, False, "auto"):
            raise ConfigError(f"sim.compile_post_physics: expected True, False or 'auto', got {comp!r}")
        want_compile = comp is True or (comp == "auto" and env.wp_device.is_cuda)
        if not (want_graph or want_compile):
            return
        saved = env._snapshot()
        if want_compile:
            self._compile()
        if want_graph:
            try:
                self._capture()
            except Exception as exc:  # pragma: no cover - CUDA only
                print(f"[env] post-physics CUDA graph capture failed ({exc!r}); running it eagerly")
                self.graph, self.parts = None, None
        env._restore(saved)

    def _compile(self) -> None:
        env = self.env
        try:
            a = torch.compile(env._post_torch, dynamic=False)
            b = torch.compile(env._post_obs, dynamic=False)
            a()
            env._reset_warp(env.reset_buf)
            b()
        except Exception as exc:  # no compiler / backend on this machine
            first = str(exc).splitlines()[0] if str(exc) else ""
            print(f"[env] torch.compile of the post-physics step failed ({type(exc).__name__}: {first}); "
                  "running it uncompiled")
            return
        self.torch_fn, self.obs_fn, self.compiled = a, b, True

    def _capture(self) -> None:
        env = self.env
        stream = torch.cuda.current_stream()
        for _ in range(2):  # warm-up on the capture stream
            self.run_eager()
        if env.cfg.sim.graph_warp_resets:
            graph = torch.cuda.CUDAGraph()
            with torch.cuda.graph(graph, stream=stream):
                self.run_eager()
            self.graph = graph
            return
        parts = []
        for fn in (self.torch_fn, self.obs_fn):
            g = torch.cuda.CUDAGraph()
            with torch.cuda.graph(g, stream=stream):
                fn()
            parts.append(g)
        self.graph, self.parts = parts[0], (parts[0], parts[1])

    def run_eager(self) -> None:
        """The three parts, without graphs (compiled functions if compiled)."""
        self.torch_fn()
        self.env._reset_warp(self.env.reset_buf)
        self.obs_fn()

    def run(self) -> None:
        if self.parts is not None:
            self.parts[0].replay()
            self.env._reset_warp(self.env.reset_buf)
            self.parts[1].replay()
        elif self.graph is not None:
            self.graph.replay()
        else:
            self.run_eager()
