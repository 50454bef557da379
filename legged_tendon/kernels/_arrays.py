"""Input checking for the kernel wrappers: accept ``wp.array`` or ``torch.Tensor`` (zero-copy)."""

from __future__ import annotations

from typing import Any

import warp as wp


def _torch():
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a hard dependency
        return None
    return torch


def as_warp(x: Any, name: str, shape: tuple[int | None, ...], dtype: Any = wp.float32,
            device: Any = None) -> wp.array:
    """Return ``x`` as a ``wp.array`` view (no copy) after checking its shape, dtype and device.

    Args:
        x: a ``wp.array`` or a ``torch.Tensor`` of the right dtype.
        name: argument name used in error messages.
        shape: expected shape; ``None`` entries match any size.
        dtype: expected Warp dtype (float32 or int32).
        device: if given, the array must live on this Warp device.

    Raises:
        ValueError: wrong type, shape, dtype or device (one line naming the argument).
    """
    torch = _torch()
    if isinstance(x, wp.array):
        arr = x
        if arr.dtype != dtype:
            raise ValueError(f"{name}: expected dtype {wp.types.type_repr(dtype)}, got {wp.types.type_repr(arr.dtype)}")
    elif torch is not None and isinstance(x, torch.Tensor):
        want = {wp.float32: torch.float32, wp.int32: torch.int32}[dtype]
        if x.dtype != want:
            raise ValueError(f"{name}: expected torch dtype {want}, got {x.dtype}")
        arr = wp.from_torch(x, dtype=dtype)
    else:
        raise ValueError(f"{name}: expected a wp.array or torch.Tensor, got {type(x).__name__}")
    if len(arr.shape) != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape)):
        want_s = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
        raise ValueError(f"{name}: expected shape {want_s}, got {tuple(arr.shape)}")
    if device is not None and wp.get_device(device) != arr.device:
        raise ValueError(f"{name}: expected device {wp.get_device(device)}, got {arr.device}")
    return arr


def out_or_new(out: Any, name: str, shape: tuple[int, ...], device: Any) -> wp.array:
    """Check a caller-provided output array, or allocate one (allocation: not for CUDA graphs)."""
    if out is None:
        return wp.zeros(shape, dtype=wp.float32, device=device)
    return as_warp(out, name, shape, device=device)
