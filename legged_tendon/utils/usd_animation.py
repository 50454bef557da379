"""Write a rollout as a time-sampled USD animation (opens in usdview, Omniverse, Blender, ...).

Stage layout::

    /rollout                      Xform, default prim; timeCodesPerSecond = framesPerSecond = fps
        ground                    static shapes (body -1), e.g. the ground plane as a finite quad
        world_0                   one Xform per written world (translated by the world offset)
            base                  one Xform per body: translate + orient time-sampled, frame k
                torso ...           at time code k; children are the body's visible shapes
                                    (Cube / Sphere / Capsule / Cylinder / Cone / Mesh) with
                                    the model's sizes, local placement and colour

Body prim transforms are the input poses exactly (world frame of that Newton world); with
several worlds, ``world_spacing`` lays the worlds out on a grid through the ``world_k`` prims.

Newton's ``ViewerUSD`` writes one instance per *shape* grouped by geometry type, needs a
``State`` per frame and adds debug instancers; this writer keeps one named prim per *body*, so
the file reads like the robot and a body's pose is one time-sampled attribute pair.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np

USD_SUFFIXES = (".usd", ".usda", ".usdc")
PLANE_HALF_SIZE = 5.0  # half width (m) of the quad drawn for an infinite ground plane


def write_usd_animation(model: Any, body_q_frames: np.ndarray, fps: float, path: str | Path, *,
                        num_worlds: int = 1, world_spacing: tuple[float, float, float] = (2.0, 2.0, 0.0),
                        overwrite: bool = False) -> Path:
    """Write body poses over time as a USD animation of the model's shapes.

    Args:
        model: finalized ``newton.Model`` (bodies, shapes, ``body_world``).
        body_q_frames: (T, model.body_count, 7) body poses in world: position xyz (m) and
            quaternion xyzw, e.g. ``np.stack([state.body_q.numpy() for each frame])``.
        fps: frames per second of the rollout (frame k is at time k / fps, s).
        path: output file, ``.usd``/``.usdc`` (binary) or ``.usda`` (text).
        num_worlds: write only the first K worlds (bodies with ``body_world`` < K); static shapes
            (``shape_body == -1``, e.g. the ground) are written once.
        world_spacing: grid spacing (m) between written worlds (``newton.utils.compute_world_offsets``);
            world 0 is never moved, world k is shifted by its grid offset (zeros: all in place).
        overwrite: replace an existing file (otherwise FileExistsError).

    Returns:
        The path written.
    """
    from pxr import Gf, Usd, UsdGeom

    path = Path(path)
    if path.suffix not in USD_SUFFIXES:
        raise ValueError(f"path: expected a {'/'.join(USD_SUFFIXES)} file, got {path.name!r}")
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path}: exists (pass overwrite=True to replace it)")
    frames = np.array(body_q_frames, dtype=np.float64)  # a copy: quaternions are renormalised below
    nb = int(model.body_count)
    if frames.ndim != 3 or frames.shape[1:] != (nb, 7) or frames.shape[0] < 1:
        raise ValueError(f"body_q_frames: expected shape (T >= 1, {nb}, 7), got {frames.shape}")
    if not np.all(np.isfinite(frames)):
        raise ValueError("body_q_frames: contains NaN or inf")
    qnorm = np.linalg.norm(frames[..., 3:7], axis=-1, keepdims=True)
    if np.any(qnorm < 1e-6):
        raise ValueError("body_q_frames: a quaternion (entries 3..6, xyzw) is zero")
    # renormalise in float64 and write double-precision orients: a float32 quaternion of a tiny
    # rotation has w == 1.0 exactly, which USD's float path turns into no rotation at all
    frames[..., 3:7] /= qnorm
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps: expected a positive frame rate, got {fps}")
    world_count = max(int(getattr(model, "world_count", 1)), 1)
    if not 1 <= num_worlds <= world_count:
        raise ValueError(f"num_worlds: expected 1..{world_count} (the model's worlds), got {num_worlds}")

    body_world = model.body_world.numpy() if nb else np.zeros(0, dtype=int)
    shape_body = model.shape_body.numpy()
    body_shapes: dict[int, list[int]] = {}
    for s, b in enumerate(shape_body):
        body_shapes.setdefault(int(b), []).append(s)

    stage = Usd.Stage.CreateInMemory()
    stage.SetTimeCodesPerSecond(float(fps))
    stage.SetFramesPerSecond(float(fps))
    stage.SetStartTimeCode(0.0)
    stage.SetEndTimeCode(float(frames.shape[0] - 1))
    UsdGeom.SetStageUpAxis(stage, "XYZ"[int(getattr(model, "up_axis", 2))])
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    root = UsdGeom.Xform.Define(stage, "/rollout")
    stage.SetDefaultPrim(root.GetPrim())
    shapes = _ShapeWriter(model, stage)

    statics = body_shapes.get(-1, [])
    if statics:
        ground = UsdGeom.Xform.Define(stage, "/rollout/ground")
        shapes.write(ground.GetPath(), statics)

    offsets = _world_offsets(num_worlds, world_spacing, int(getattr(model, "up_axis", 2)))
    for w in range(num_worlds):
        wprim = UsdGeom.Xform.Define(stage, f"/rollout/world_{w}")
        if np.any(offsets[w] != 0.0):
            wprim.AddTranslateOp().Set(Gf.Vec3d(*offsets[w].tolist()))
        # bodies of world w; global bodies (world -1) go with world 0
        bodies = [b for b in range(nb) if int(body_world[b]) == w or (w == 0 and int(body_world[b]) == -1)]
        names = _unique_names([model.body_label[b] for b in bodies])
        for b, name in zip(bodies, names):
            xf = UsdGeom.Xform.Define(stage, wprim.GetPath().AppendChild(name))
            t_op = xf.AddTranslateOp(UsdGeom.XformOp.PrecisionDouble)
            r_op = xf.AddOrientOp(UsdGeom.XformOp.PrecisionDouble)
            for k, pose in enumerate(frames[:, b].tolist()):
                t_op.Set(Gf.Vec3d(pose[0], pose[1], pose[2]), float(k))
                r_op.Set(Gf.Quatd(pose[6], pose[3], pose[4], pose[5]), float(k))
            shapes.write(xf.GetPath(), body_shapes.get(b, []))

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    if not stage.GetRootLayer().Export(str(tmp)):
        raise OSError(f"{tmp}: USD export failed")
    os.replace(tmp, path)
    return path


def _world_offsets(n: int, spacing: tuple[float, float, float], up_axis: int) -> np.ndarray:
    """(n, 3) grid offsets (m) relative to world 0 (which stays in place)."""
    if n == 1:
        return np.zeros((1, 3))
    from newton.utils import compute_world_offsets

    off = np.asarray(compute_world_offsets(n, tuple(float(x) for x in spacing), up_axis), dtype=np.float64)
    return off - off[0]


def _unique_names(labels: list[str]) -> list[str]:
    """Valid, unique prim names from Newton labels (their last path component)."""
    from pxr import Tf

    out: list[str] = []
    seen: set[str] = set()
    for label in labels:
        base = Tf.MakeValidIdentifier(str(label).rstrip("/").rsplit("/", 1)[-1] or "body")
        name, i = base, 1
        while name in seen:
            name, i = f"{base}_{i}", i + 1
        seen.add(name)
        out.append(name)
    return out


class _ShapeWriter:
    """Writes the model's visible shapes as UsdGeom gprims under a parent prim."""

    def __init__(self, model: Any, stage: Any):
        import newton

        self.newton = newton
        self.stage = stage
        self.model = model
        self.type = model.shape_type.numpy()
        self.scale = model.shape_scale.numpy()
        self.xform = model.shape_transform.numpy()
        self.flags = model.shape_flags.numpy()
        self.color = model.shape_color.numpy() if getattr(model, "shape_color", None) is not None else None
        self.labels = list(model.shape_label)
        self.skipped: list[str] = []

    def write(self, parent_path: Any, shape_ids: list[int]) -> None:
        visible = [s for s in shape_ids if self.flags[s] & int(self.newton.ShapeFlags.VISIBLE)]
        for s, name in zip(visible, _unique_names([self.labels[s] for s in visible])):
            self._write_one(parent_path.AppendChild(name), s)
        if self.skipped:
            warnings.warn(f"write_usd_animation: shapes without a USD form left out: {self.skipped}", stacklevel=3)
            self.skipped = []

    def _write_one(self, path: Any, s: int) -> None:
        from pxr import Gf, UsdGeom

        G = self.newton.GeoType
        t, sc = int(self.type[s]), self.scale[s].astype(float)
        if t == G.BOX:
            g = UsdGeom.Cube.Define(self.stage, path)
            g.CreateSizeAttr(2.0)  # scale = half extents
        elif t in (G.SPHERE, G.ELLIPSOID):
            g = UsdGeom.Sphere.Define(self.stage, path)
            g.CreateRadiusAttr(1.0 if t == G.ELLIPSOID else sc[0])
        elif t in (G.CAPSULE, G.CYLINDER, G.CONE):
            cls = {G.CAPSULE: UsdGeom.Capsule, G.CYLINDER: UsdGeom.Cylinder, G.CONE: UsdGeom.Cone}[t]
            g = cls.Define(self.stage, path)
            g.CreateRadiusAttr(sc[0])
            g.CreateHeightAttr(2.0 * sc[1])
            g.CreateAxisAttr(UsdGeom.Tokens.z)
        elif t == G.PLANE:
            hx = sc[0] if sc[0] > 0 else PLANE_HALF_SIZE
            hy = sc[1] if sc[1] > 0 else PLANE_HALF_SIZE
            g = UsdGeom.Mesh.Define(self.stage, path)
            g.CreatePointsAttr([Gf.Vec3f(-hx, -hy, 0), Gf.Vec3f(hx, -hy, 0), Gf.Vec3f(hx, hy, 0), Gf.Vec3f(-hx, hy, 0)])
            g.CreateFaceVertexCountsAttr([4])
            g.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
        elif t in (G.MESH, G.CONVEX_MESH) and self.model.shape_source[s] is not None:
            src = self.model.shape_source[s]
            g = UsdGeom.Mesh.Define(self.stage, path)
            verts = np.asarray(src.vertices, dtype=np.float64) * sc
            tris = np.asarray(src.indices, dtype=np.int64).reshape(-1, 3)
            g.CreatePointsAttr([Gf.Vec3f(*v) for v in verts.tolist()])
            g.CreateFaceVertexCountsAttr([3] * len(tris))
            g.CreateFaceVertexIndicesAttr(tris.ravel().tolist())
        else:
            self.skipped.append(self.labels[s])
            return
        pos, q = self.xform[s, :3].astype(float), self.xform[s, 3:7].astype(float)
        q = q / np.linalg.norm(q)
        g.AddTranslateOp(UsdGeom.XformOp.PrecisionDouble).Set(Gf.Vec3d(*pos.tolist()))
        g.AddOrientOp(UsdGeom.XformOp.PrecisionDouble).Set(Gf.Quatd(q[3], q[0], q[1], q[2]))
        if t == G.BOX or t == G.ELLIPSOID:
            g.AddScaleOp().Set(Gf.Vec3f(*sc.tolist()))
        if self.color is not None:
            g.CreateDisplayColorAttr([Gf.Vec3f(*self.color[s].astype(float).tolist())])
