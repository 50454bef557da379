"""write_usd_animation: a rollout of the biped (RobotWorlds) written as time-sampled USD, read back
with pxr. Expected poses are the input frames and the model's own shape placements."""

from __future__ import annotations

import numpy as np
import pytest

from legged_tendon.assets.mjcf_writer import standing_height
from legged_tendon.assets.robot_params import JOINT_NAMES, LEG_NAMES, load_robot_params
from legged_tendon.utils.usd_animation import write_usd_animation

pytest.importorskip("pxr")
from pxr import Usd, UsdGeom

FPS = 50.0
pytestmark = pytest.mark.slow  # builds Newton worlds


def _worlds(num_envs: int):
    from legged_tendon import ROBOTS_DIR
    from legged_tendon.sim.world import RobotWorlds

    p = load_robot_params()
    q0 = np.array([p.default_angle(s, j) for s in LEG_NAMES for j in JOINT_NAMES])
    return RobotWorlds(ROBOTS_DIR / "tendon_biped" / "tendon_biped.xml", num_envs, q0, standing_height(p) + 0.002,
                       device="cpu")


@pytest.fixture(scope="module")
def rollout():
    """Two worlds, 6 frames of the robot falling freely (no torques) plus a known yaw on world 0."""
    w = _worlds(2)
    frames = []
    for _ in range(6):
        w.step()
        frames.append(w.state.body_q.numpy().copy())
    frames = np.stack(frames).astype(np.float64)
    frames[3, 0, 3:7] = [0.0, 0.0, np.sin(0.3), np.cos(0.3)]  # base yawed by 0.6 rad at frame 3
    frames[3, 0, :3] += [0.1, -0.2, 0.05]
    return w.model, frames


def _pose(stage: Usd.Stage, path: str, frame: int) -> tuple[np.ndarray, np.ndarray]:
    """World position (m) and rotation matrix of a prim at a time code."""
    m = UsdGeom.Xformable(stage.GetPrimAtPath(path)).ComputeLocalToWorldTransform(Usd.TimeCode(frame))
    mat = np.array(m, dtype=np.float64)  # row-vector convention: rows 0..2 = rotated axes, row 3 = translation
    return mat[3, :3], mat[:3, :3].T


def _quat_matrix(q_xyzw: np.ndarray) -> np.ndarray:
    x, y, z, w = q_xyzw
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def test_body_prims_follow_the_frames(rollout, tmp_path):
    model, frames = rollout
    out = write_usd_animation(model, frames, FPS, tmp_path / "roll.usda")
    stage = Usd.Stage.Open(str(out))
    assert stage.GetTimeCodesPerSecond() == FPS
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, 5.0)
    labels = [lbl.rsplit("/", 1)[-1] for lbl in model.body_label]
    for b in (0, labels.index("left_foot"), labels.index("right_shank")):
        prim = stage.GetPrimAtPath(f"/rollout/world_0/{labels[b]}")
        assert prim.IsValid(), labels[b]
        samples = UsdGeom.Xformable(prim).GetOrderedXformOps()[0].GetTimeSamples()
        assert samples == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
        for k in range(6):
            pos, rot = _pose(stage, f"/rollout/world_0/{labels[b]}", k)
            np.testing.assert_allclose(pos, frames[k, b, :3], atol=1e-6)
            np.testing.assert_allclose(rot, _quat_matrix(frames[k, b, 3:7]), atol=1e-6)
    _, rot = _pose(stage, "/rollout/world_0/base", 3)
    np.testing.assert_allclose(rot[:2, 0], [np.cos(0.6), np.sin(0.6)], atol=1e-6)  # yaw written in
    assert not stage.GetPrimAtPath("/rollout/world_1").IsValid(), "default: first world only"


def test_shapes_carry_the_model_geometry(rollout, tmp_path):
    model, frames = rollout
    stage = Usd.Stage.Open(str(write_usd_animation(model, frames, FPS, tmp_path / "roll.usd")))
    torso = UsdGeom.Cube(stage.GetPrimAtPath("/rollout/world_0/base/torso"))
    head = UsdGeom.Sphere(stage.GetPrimAtPath("/rollout/world_0/base/head"))
    thigh = UsdGeom.Capsule(stage.GetPrimAtPath("/rollout/world_0/left_thigh/left_thigh"))
    assert torso and head and thigh
    assert head.GetRadiusAttr().Get() == pytest.approx(0.11)  # robot.toml head_radius
    assert thigh.GetRadiusAttr().Get() == pytest.approx(0.045) and thigh.GetHeightAttr().Get() == pytest.approx(0.28)
    # torso box (0.22, 0.32, 0.50) m centred 0.17 m above the base origin, at frame 3 (yawed base)
    pos, _ = _pose(stage, "/rollout/world_0/base/torso", 3)
    base_rot = _quat_matrix(frames[3, 0, 3:7])
    np.testing.assert_allclose(pos, frames[3, 0, :3] + base_rot @ [0.0, 0.0, 0.17], atol=1e-6)
    bbox = UsdGeom.BBoxCache(Usd.TimeCode(0), ["default"]).ComputeLocalBound(torso.GetPrim()).ComputeAlignedRange()
    np.testing.assert_allclose(np.array(bbox.GetSize()), [0.22, 0.32, 0.50], atol=1e-6)
    color = torso.GetDisplayColorAttr().Get()[0]
    assert tuple(color) == pytest.approx((0.7, 0.7, 0.75))  # MJCF rgba of the torso
    ground = stage.GetPrimAtPath("/rollout/ground/ground_plane")
    assert ground.IsA(UsdGeom.Mesh)


def test_animation_passes_the_openusd_validators(rollout, tmp_path):
    from pxr import UsdValidation

    model, frames = rollout
    stage = Usd.Stage.Open(str(write_usd_animation(model, frames, FPS, tmp_path / "v.usda", num_worlds=2)))
    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    errors = UsdValidation.ValidationContext(validators).Validate(stage)
    assert [f"{e.GetName()}: {e.GetMessage()}" for e in errors] == []


def test_several_worlds_are_laid_out_side_by_side(rollout, tmp_path):
    model, frames = rollout
    stage = Usd.Stage.Open(str(write_usd_animation(model, frames, FPS, tmp_path / "two.usda", num_worlds=2,
                                                   world_spacing=(3.0, 0.0, 0.0))))
    labels = [lbl.rsplit("/", 1)[-1] for lbl in model.body_label]
    nb = len(labels) // 2
    pos0, _ = _pose(stage, "/rollout/world_0/base", 2)
    pos1, _ = _pose(stage, "/rollout/world_1/base", 2)
    np.testing.assert_allclose(pos0, frames[2, 0, :3], atol=1e-6)
    np.testing.assert_allclose(pos1, frames[2, nb, :3] + [3.0, 0.0, 0.0], atol=1e-6)
    assert len(stage.GetPrimAtPath("/rollout/world_1").GetChildren()) == nb


def test_refuses_to_overwrite_and_bad_input(rollout, tmp_path):
    model, frames = rollout
    path = tmp_path / "roll.usda"
    write_usd_animation(model, frames, FPS, path)
    with pytest.raises(FileExistsError, match="overwrite=True"):
        write_usd_animation(model, frames, FPS, path)
    shifted = frames.copy()
    shifted[:, :, 0] += 1.0
    write_usd_animation(model, shifted, FPS, path, overwrite=True)
    pos, _ = _pose(Usd.Stage.Open(str(path)), "/rollout/world_0/base", 0)
    assert pos[0] == pytest.approx(frames[0, 0, 0] + 1.0)
    with pytest.raises(ValueError, match="body_q_frames"):
        write_usd_animation(model, frames[:, :5], FPS, tmp_path / "a.usda")
    bad = frames.copy()
    bad[1, 2, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        write_usd_animation(model, bad, FPS, tmp_path / "b.usda")
    bad = frames.copy()
    bad[0, 1, 3:7] = 0.0
    with pytest.raises(ValueError, match="quaternion"):
        write_usd_animation(model, bad, FPS, tmp_path / "q.usda")
    with pytest.raises(ValueError, match="fps"):
        write_usd_animation(model, frames, 0.0, tmp_path / "c.usda")
    with pytest.raises(ValueError, match="num_worlds"):
        write_usd_animation(model, frames, FPS, tmp_path / "d.usda", num_worlds=3)
    with pytest.raises(ValueError, match="path"):
        write_usd_animation(model, frames, FPS, tmp_path / "e.json")
