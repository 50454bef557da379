"""play.py --video: an MP4 of a rollout through MuJoCo's offscreen renderer, or one clear line without OpenGL.

Both cases run in a subprocess: MuJoCo reads MUJOCO_GL once per process."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

SCRIPT = textwrap.dedent("""
    import sys
    import numpy as np
    from legged_tendon import ROBOTS_DIR
    from legged_tendon.assets.robot_params import load_robot_params
    from legged_tendon.rl.rollout import Rollout
    from legged_tendon.rl.video import VideoError, write_rollout_video

    T, D = 12, 10
    names = ["left_hip_pitch", "left_hip_roll", "left_hip_yaw", "left_knee_pitch", "left_ankle_pitch",
             "right_hip_pitch", "right_hip_roll", "right_hip_yaw", "right_knee_pitch", "right_ankle_pitch"]
    pos = np.zeros((T, 1, 3)); pos[:, 0, 2] = 0.85 + 0.02 * np.arange(T)       # the base rises 2 cm per step
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (T, 1, 1))
    q = np.zeros((T, 1, D)); q[:, 0, 3] = np.linspace(0.0, 1.0, T)             # the left knee bends
    ro = Rollout({"base_pos": pos, "base_quat": quat, "q": q}, np.zeros((T, 1), bool), np.zeros((T, 1), bool),
                 None, 0.02, 0.85)
    mjcf = ROBOTS_DIR / "tendon_biped" / "tendon_biped.xml"
    try:
        p = write_rollout_video(mjcf, ro, names, sys.argv[1], width=160, height=128)
    except VideoError as exc:
        print("VIDEOERROR", exc)
        raise SystemExit(0)
    import imageio.v2 as imageio
    frames = [f for f in imageio.get_reader(str(p))]
    print("FRAMES", len(frames), frames[0].shape, float(np.abs(frames[-1].astype(float) - frames[0]).mean()))
""")


def _run(tmp_path, gl: str) -> str:
    env = {**os.environ, "MUJOCO_GL": gl, "PYOPENGL_PLATFORM": gl}
    r = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path / "v.mp4")], env=env, capture_output=True,
                       text=True, check=False, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    return next((ln for ln in r.stdout.splitlines() if ln.startswith(("FRAMES", "VIDEOERROR"))), r.stdout[-500:])


def test_video_has_one_frame_per_step_and_shows_the_motion(tmp_path):
    out = _run(tmp_path, "egl")
    if out.startswith("VIDEOERROR") and "OpenGL" in out:
        pytest.skip(f"no EGL on this machine: {out}")
    assert out.startswith("FRAMES"), out
    n, rest = out.split(" ", 2)[1:]
    assert int(n) == 12
    assert rest.startswith("(128, 160, 3)"), rest
    assert float(rest.rsplit(" ", 1)[1]) > 0.5  # the robot moved between the first and the last frame
    assert not (tmp_path / "v.mp4.tmp.mp4").exists()


def test_without_opengl_the_error_is_one_line_naming_it(tmp_path):
    out = _run(tmp_path, "disable")
    assert out.startswith("VIDEOERROR no OpenGL context for MuJoCo's offscreen renderer (MUJOCO_GL=disable"), out
    assert not (tmp_path / "v.mp4").exists()
