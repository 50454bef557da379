"""An MP4 of a recorded rollout (one env) through MuJoCo's offscreen renderer.

MuJoCo renders with an OpenGL context: ``MUJOCO_GL=egl`` (a GPU machine's EGL, or Mesa's on a CPU machine
with ``libEGL_mesa``) or ``osmesa``. ``play.py --video`` sets ``MUJOCO_GL=egl`` (and ``PYOPENGL_PLATFORM``)
before anything imports MuJoCo unless they are set already; without a context, :class:`VideoError` says so
in one line. Frames are encoded with imageio's FFmpeg plugin (the ``imageio-ffmpeg`` wheel ships an
``ffmpeg`` binary), H.264 at the control rate.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from legged_tendon.rl.rollout import Rollout


class VideoError(RuntimeError):
    """The video cannot be made here (no OpenGL context, no encoder); the message says why in one line."""


def _model(mjcf_path: Path):
    """The robot's MJCF plus a ground plane and a light (the asset itself has neither: Newton adds the ground)."""
    import mujoco

    spec = mujoco.MjSpec.from_file(str(mjcf_path))
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[20.0, 20.0, 0.1], rgba=[0.55, 0.6, 0.65, 1.0])
    spec.worldbody.add_light(pos=[0.0, -2.0, 4.0], dir=[0.0, 0.5, -1.0], diffuse=[0.8, 0.8, 0.8])
    return spec.compile()


def qpos_of(model, ro: Rollout, joint_names: list[str], env: int = 0) -> np.ndarray:
    """(T, nq) MuJoCo qpos of env ``env``: the free joint from ``base_pos`` / ``base_quat`` (x, y, z, w ->
    MuJoCo's w, x, y, z) and each joint of ``joint_names`` from ``q`` (rad), matched by name."""
    import mujoco

    c = ro.channels
    T = ro.num_steps
    qpos = np.tile(model.qpos0, (T, 1))
    free = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
    if not free:
        raise VideoError("the robot's MJCF has no free joint (a floating base is expected)")
    a = int(model.jnt_qposadr[free[0]])
    qpos[:, a:a + 3] = c["base_pos"][:, env]
    quat = c["base_quat"][:, env]
    qpos[:, a + 3:a + 7] = np.concatenate([quat[:, 3:4], quat[:, :3]], axis=1)
    for k, name in enumerate(joint_names):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            raise VideoError(f"joint {name!r} of the env is not in the robot's MJCF")
        qpos[:, int(model.jnt_qposadr[jid])] = c["q"][:, env, k]
    return qpos


def write_rollout_video(mjcf_path: Path, ro: Rollout, joint_names: list[str], path: Path, *, env: int = 0,
                        width: int = 640, height: int = 480, track_body: str = "base") -> Path:
    """Render env ``env`` of ``ro`` (one frame per control step, camera tracking ``track_body`` from the side)
    into the MP4 ``path``; returns it. VideoError without an OpenGL context or an encoder."""
    try:
        import mujoco
    except ImportError as exc:  # pragma: no cover - mujoco comes with newton[sim]
        raise VideoError(f"MuJoCo is not installed ({exc})") from None
    try:
        import imageio.v2 as imageio
    except ImportError:
        raise VideoError("no video encoder: pip install imageio imageio-ffmpeg") from None
    model = _model(Path(mjcf_path))
    data = mujoco.MjData(model)
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as exc:  # noqa: BLE001 - the GL backends raise several kinds (ImportError, RuntimeError, ...)
        gl = os.environ.get("MUJOCO_GL", "(unset)")
        raise VideoError(f"no OpenGL context for MuJoCo's offscreen renderer (MUJOCO_GL={gl}; use egl or osmesa "
                         f"where a driver or Mesa is installed): {' '.join(str(exc).split())[:160]}") from None
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    cam.trackbodyid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, track_body)
    cam.distance, cam.azimuth, cam.elevation = 3.5, 90.0, -10.0
    qpos = qpos_of(model, ro, joint_names, env)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.mp4")
    try:
        with imageio.get_writer(tmp, fps=1.0 / ro.dt, codec="libx264", macro_block_size=16, quality=7) as w:
            for t in range(qpos.shape[0]):
                data.qpos[:] = qpos[t]
                mujoco.mj_kinematics(model, data)
                renderer.update_scene(data, camera=cam)
                w.append_data(renderer.render())
        os.replace(tmp, path)
    except (OSError, RuntimeError, ValueError) as exc:
        tmp.unlink(missing_ok=True)
        raise VideoError(f"{path}: encoding failed ({' '.join(str(exc).split())[:160]})") from None
    finally:
        renderer.close()
    return path
