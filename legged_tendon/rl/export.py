"""Policy export (TorchScript + ONNX, observation normaliser included) and an ONNX/torch check.

``policy.onnx`` is one self-contained file (weights inside; split into ``policy.onnx.data`` only above
ONNX's 2 GB protobuf limit) carrying what a deployment stack needs as ``metadata_props`` (read them back
with :func:`read_onnx_metadata`): joint names and order, default joint positions (rad), action scale
(rad per unit for P control, N*m per unit for T), joint-space gains kp (N*m/rad) and kd (N*m*s/rad),
control type, control period (s), action clip, observation layout (terms, widths, scales, clip).
Every value is a JSON string.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

ONNX_LIMIT = 2 * 1024**3  # protobuf's size limit, bytes


def policy_metadata(env: Any) -> dict[str, Any]:
    """What a deployment needs to run the exported policy on the robot, from a built env."""
    spec = env.setup.spec
    lay = env.obs
    policy_terms = list(lay.groups["policy"])
    return {
        "task": type(env).__name__,
        "robot": env.robot.name,
        "joint_names": list(env.joint_names),
        "default_joint_pos": [float(x) for x in spec.q_default],
        "action_scale": [float(x) for x in spec.action_scale],
        "kp": [float(x) for x in spec.kp],
        "kd": [float(x) for x in spec.kd],
        "control_type": str(spec.use.control_type),
        "actuator_model": str(spec.use.model),
        "control_dt": float(env.dt),
        "physics_dt": float(env.physics_dt),
        "action_clip": float(env.cfg.control.clip_actions),
        "observation_terms": policy_terms,
        "observation_widths": [int(lay.width[n]) for n in policy_terms],
        "observation_scales": [float(lay.scale[n]) for n in policy_terms],
        "observation_clip": float(lay.clip),
        "units": "rad, rad/s, N*m, s (SI)",
    }


def export_policy(runner: Any, out_dir: Path, metadata: dict[str, Any] | None = None) -> dict[str, Path]:
    """Write policy.pt (TorchScript) and a single-file policy.onnx with ``metadata`` (see the module doc)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    runner.export_policy_to_jit(str(out_dir), "policy.pt")
    runner.export_policy_to_onnx(str(out_dir), "policy.onnx")
    path = out_dir / "policy.onnx"
    finish_onnx(path, metadata or {})
    return {"jit": out_dir / "policy.pt", "onnx": path}


def finish_onnx(path: Path, metadata: dict[str, Any]) -> None:
    """Pull external weights into ``path`` (unless beyond 2 GB) and set ``metadata`` as JSON metadata_props."""
    import onnx

    model = onnx.load(str(path), load_external_data=True)
    del model.metadata_props[:]
    for k, v in metadata.items():
        p = model.metadata_props.add()
        p.key, p.value = str(k), json.dumps(v)
    data = path.with_name(path.name + ".data")
    big = model.ByteSize() > ONNX_LIMIT
    tmp = path.with_name(path.name + ".tmp")
    if big:
        onnx.save_model(model, str(tmp), save_as_external_data=True, all_tensors_to_one_file=True,
                        location=data.name)
    else:
        onnx.save_model(model, str(tmp), save_as_external_data=False)
    tmp.replace(path)
    if not big and data.exists():
        data.unlink()


def read_onnx_metadata(path: Path | str) -> dict[str, Any]:
    """The metadata of an exported policy.onnx, values decoded from JSON."""
    import onnx

    model = onnx.load(str(path), load_external_data=False)
    return {p.key: json.loads(p.value) for p in model.metadata_props}


def check_onnx(onnx_path: Path, jit_path: Path, obs_dim: int, samples: int = 64, seed: int = 0) -> float:
    """Max |onnx - torchscript| action difference on random observations (both exports of one policy)."""
    import onnxruntime as ort

    rng = np.random.default_rng(seed)
    x = rng.normal(size=(samples, obs_dim)).astype(np.float32)
    sess = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    ref = torch.jit.load(str(jit_path))(torch.from_numpy(x)).detach().numpy()
    got = np.concatenate([sess.run(None, {"obs": x[i:i + 1]})[0] for i in range(samples)])
    return float(np.abs(got - ref).max())
