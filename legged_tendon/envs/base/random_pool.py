"""One block of uniform random numbers per step, sliced by name.

All randomness of the step (reset noise, domain randomisation, observation noise, pushes) reads from
this pool, refreshed by a single launch before the step. The rest of the step then contains no RNG
calls, so it can be captured as a CUDA graph and replayed with fresh numbers each step.
"""

from __future__ import annotations

import torch


class RandomPool:
    """Named (N, width) slices of uniform [0, 1) numbers, redrawn by ``refresh()``."""

    def __init__(self, num_envs: int, device: str, generator: torch.Generator):
        self.num_envs, self.device, self.generator = num_envs, device, generator
        self._layout: dict[str, tuple[int, int]] = {}
        self._width = 0
        self.buf: torch.Tensor | None = None

    def reserve(self, name: str, width: int) -> None:
        """Reserve ``width`` columns under ``name`` (before ``finalize``)."""
        if self.buf is not None:
            raise RuntimeError("RandomPool: reserve() after finalize()")
        if name in self._layout:
            raise ValueError(f"RandomPool: {name!r} reserved twice")
        self._layout[name] = (self._width, int(width))
        self._width += int(width)

    def finalize(self) -> None:
        self.buf = torch.empty(self.num_envs, max(self._width, 1), device=self.device)
        self.refresh()

    def refresh(self) -> None:
        """Redraw every number (one launch)."""
        self.buf.uniform_(0.0, 1.0, generator=self.generator)

    def u(self, name: str) -> torch.Tensor:
        """Uniform [0, 1) slice (N, width) reserved under ``name`` (a view: do not keep across steps)."""
        o, w = self._layout[name]
        return self.buf[:, o:o + w]

    def sym(self, name: str) -> torch.Tensor:
        """Uniform [-1, 1) version of ``u(name)``."""
        return 2.0 * self.u(name) - 1.0
