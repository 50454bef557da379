"""Policy export (TorchScript + ONNX, observation normaliser included) and an ONNX/torch check."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch


def export_policy(runner, out_dir: Path) -> dict[str, Path]:
    """Write policy.pt (TorchScript) and policy.onnx (+ policy.onnx.data if torch splits weights)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    runner.export_policy_to_jit(str(out_dir), "policy.pt")
    runner.export_policy_to_onnx(str(out_dir), "policy.onnx")
    return {"jit": out_dir / "policy.pt", "onnx": out_dir / "policy.onnx"}


def check_onnx(onnx_path: Path, jit_path: Path, obs_dim: int, samples: int = 64, seed: int = 0) -> float:
    """Max |onnx - torchscript| action difference on random observations (both exports of one policy)."""
    import onnxruntime as ort

    rng = np.random.default_rng(seed)
    x = rng.normal(size=(samples, obs_dim)).astype(np.float32)
    sess = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    ref = torch.jit.load(str(jit_path))(torch.from_numpy(x)).detach().numpy()
    got = np.concatenate([sess.run(None, {"obs": x[i:i + 1]})[0] for i in range(samples)])
    return float(np.abs(got - ref).max())
