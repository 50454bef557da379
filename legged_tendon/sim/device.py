"""Device set-up shared by the env and the benchmarks."""

from __future__ import annotations

import warp as wp


def share_stream_with_torch(device: str) -> None:
    """On CUDA, make torch issue its kernels on Warp's stream for ``device`` so Warp launches (physics,
    actuator chain) and torch ops (observations, rewards, PPO) are ordered without host syncs.
    (Warp cannot capture graphs on torch's legacy default stream, so torch moves to Warp's.)"""
    if not device.startswith("cuda"):
        return
    import torch

    dev = wp.get_device(device)
    wp.set_device(dev)
    torch.cuda.set_device(torch.device(device))
    torch.cuda.set_stream(wp.stream_to_torch(wp.get_stream(dev)))
