"""The generated USD robot (tendon_biped.usda): up to date, valid UsdPhysics, and the same robot as
the MJCF once Newton imports it (names, DOF order, limits, inertials, shapes, the MuJoCo model the
solver builds) and it stands under the P-mode actuator chain like the MJCF does.

Expected values come from robot.toml, written-out formulas, or the MJCF import of the same robot.
"""

from __future__ import annotations

import math
import shutil
from types import SimpleNamespace

import numpy as np
import pytest

from legged_tendon import ROBOTS_DIR
from legged_tendon.assets import generate
from legged_tendon.assets.loader import check_joint_order, load_robot_builder, robot_asset_path
from legged_tendon.assets.mjcf_writer import standing_height
from legged_tendon.assets.robot_params import JOINT_NAMES, LEG_NAMES, load_robot_params
from legged_tendon.assets.usd_writer import principal_axes, usd_string

pxr = pytest.importorskip("pxr")
from pxr import Usd, UsdGeom, UsdPhysics

ROBOT_DIR = ROBOTS_DIR / "tendon_biped"
USDA = ROBOT_DIR / "tendon_biped.usda"
LEFT_RANGES = {"hip_pitch": (-1.8, 0.6), "hip_roll": (-0.35, 0.45), "hip_yaw": (-0.5, 0.5),
               "knee_pitch": (0.0, 2.3), "ankle_pitch": (-0.9, 0.7)}  # robot.toml [joints], rad
MASSES = {"base": 21.0, "hip_pitch_link": 0.35, "hip_roll_link": 0.35, "thigh": 1.6, "shank": 0.8, "foot": 0.4}


def tail(label: str) -> str:
    return label.rsplit("/", 1)[-1]


def expected_range(side: str, joint: str) -> tuple[float, float]:
    lo, hi = LEFT_RANGES[joint]
    return (-hi, -lo) if side == "right" and joint in ("hip_roll", "hip_yaw") else (lo, hi)


# ---------------------------------------------------------------- the file itself
def test_committed_usd_is_what_robot_toml_generates():
    assert USDA.read_text() == usd_string(load_robot_params(ROBOT_DIR / "robot.toml")), \
        "tendon_biped.usda is stale: run python -m legged_tendon.assets.generate"


def test_generate_check_covers_both_files(tmp_path, monkeypatch):
    folder = tmp_path / "tendon_biped"
    folder.mkdir()
    for name in ("robot.toml", "tendon_biped.xml", "tendon_biped.usda"):
        shutil.copy(ROBOT_DIR / name, folder / name)
    monkeypatch.setattr(generate, "robot_dir", lambda robot: tmp_path / robot)
    assert generate.main(["--check"]) == 0
    (folder / "tendon_biped.usda").write_text((folder / "tendon_biped.usda").read_text().replace("0.35", "0.36"))
    assert generate.main(["--check"]) == 1
    (folder / "tendon_biped.usda").unlink()
    assert generate.main(["--check"]) == 1
    assert generate.main([]) == 0  # regenerates both
    assert (folder / "tendon_biped.usda").read_text() == USDA.read_text()
    assert (folder / "tendon_biped.xml").read_text() == (ROBOT_DIR / "tendon_biped.xml").read_text()


def test_usd_stage_is_a_floating_usdphysics_articulation():
    stage = Usd.Stage.Open(str(USDA))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert UsdPhysics.GetStageKilogramsPerUnit(stage) == 1.0
    prims = list(stage.Traverse())
    roots = [p for p in prims if p.HasAPI(UsdPhysics.ArticulationRootAPI)]
    assert [p.GetName() for p in roots] == ["base"]
    bodies = {p.GetName(): p for p in prims if p.HasAPI(UsdPhysics.RigidBodyAPI)}
    assert len(bodies) == 11
    assert sum(UsdPhysics.MassAPI(p).GetMassAttr().Get() for p in bodies.values()) == pytest.approx(28.0, abs=1e-5)
    joints = [p for p in prims if p.IsA(UsdPhysics.Joint)]
    assert all(p.IsA(UsdPhysics.RevoluteJoint) for p in joints) and len(joints) == 10
    assert not any(p.IsA(UsdPhysics.Scene) or p.IsA(UsdGeom.Plane) for p in prims), "the scene adds ground and physics"
    for j in joints:  # no joint to the world: the base floats
        assert UsdPhysics.Joint(j).GetBody0Rel().GetTargets(), j.GetPath()
    by_name = {j.GetName(): UsdPhysics.RevoluteJoint(j) for j in joints}
    for side in LEG_NAMES:
        for jn in JOINT_NAMES:
            lo, hi = expected_range(side, jn)
            j = by_name[f"{side}_{jn}"]
            assert j.GetLowerLimitAttr().Get() == pytest.approx(math.degrees(lo), abs=1e-4)  # USD: degrees
            assert j.GetUpperLimitAttr().Get() == pytest.approx(math.degrees(hi), abs=1e-4)
    colliders = [p for p in prims if p.HasAPI(UsdPhysics.CollisionAPI)]
    assert sorted(p.GetTypeName() for p in colliders).count("Capsule") == 6 and len(colliders) == 12


def test_usd_passes_the_openusd_validators():
    """usd-core's validators (UsdPhysics joint/rigid-body/collider/articulation checks among them)."""
    from pxr import UsdValidation

    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    assert any("PhysicsJointChecker" in v.GetMetadata().name for v in validators)
    errors = UsdValidation.ValidationContext(validators).Validate(Usd.Stage.Open(str(USDA)))
    assert [f"{e.GetName()}: {e.GetMessage()}" for e in errors] == []


def test_principal_axes_reconstruct_the_tensor(rng):
    for _ in range(20):
        a = rng.normal(size=(3, 3))
        inertia = a @ a.T + 0.1 * np.eye(3)
        d, (w, x, y, z) = principal_axes(inertia)
        rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
        np.testing.assert_allclose(rot @ np.diag(d) @ rot.T, inertia, atol=1e-12)
    d, q = principal_axes(np.diag([3.0, 1.0, 2.0]))
    assert d.tolist() == [3.0, 1.0, 2.0] and q == (1.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="symmetric"):
        principal_axes(np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]))
    with pytest.raises(ValueError, match="positive semi-definite"):
        principal_axes(np.diag([1.0, -1.0, 1.0]))


# ---------------------------------------------------------------- Newton import
@pytest.fixture(scope="module")
def builders():
    return {kind: load_robot_builder(kind) for kind in ("mjcf", "usd")}


def test_newton_imports_usd_with_the_mjcf_joint_layout(builders):
    u, m = builders["usd"], builders["mjcf"]
    assert u.joint_dof_count == 16 and u.joint_coord_count == 17
    names = [tail(lbl) for lbl in u.joint_label]
    assert names == ["root"] + [f"{s}_{j}" for s in LEG_NAMES for j in JOINT_NAMES]
    assert names == [tail(lbl) for lbl in m.joint_label]
    assert [tail(lbl) for lbl in u.body_label] == [tail(lbl) for lbl in m.body_label]
    assert list(u.joint_type) == list(m.joint_type)
    assert list(u.joint_parent) == list(m.joint_parent) and list(u.joint_child) == list(m.joint_child)
    np.testing.assert_allclose(np.array(u.joint_axis), np.array(m.joint_axis), atol=0)
    np.testing.assert_allclose(np.array(u.joint_X_p), np.array(m.joint_X_p), atol=1e-6)
    np.testing.assert_allclose(np.array(u.joint_X_c), np.array(m.joint_X_c), atol=1e-6)
    np.testing.assert_allclose(np.array(u.body_q), np.array(m.body_q), atol=1e-6)


def test_usd_limits_and_joint_parameters_match_robot_toml(builders):
    u, m = builders["usd"], builders["mjcf"]
    lo = [expected_range(s, j)[0] for s in LEG_NAMES for j in JOINT_NAMES]
    hi = [expected_range(s, j)[1] for s in LEG_NAMES for j in JOINT_NAMES]
    for b in (u, m):
        np.testing.assert_allclose(b.joint_limit_lower[6:], lo, atol=1e-6)
        np.testing.assert_allclose(b.joint_limit_upper[6:], hi, atol=1e-6)
        np.testing.assert_allclose(b.joint_armature[6:], 0.03, rtol=1e-6)  # robot.toml [joints]
        np.testing.assert_allclose(b.joint_damping[6:], 0.5, rtol=1e-6)  # N*m*s/rad
        np.testing.assert_allclose(b.joint_friction[6:], 0.0, atol=1e-9)


def test_usd_inertials_match_mjcf(builders):
    u, m = builders["usd"], builders["mjcf"]
    masses = [MASSES[tail(lbl).removeprefix("left_").removeprefix("right_")] for lbl in u.body_label]
    np.testing.assert_allclose(u.body_mass, masses, rtol=1e-6)
    assert sum(u.body_mass) == pytest.approx(28.0, abs=1e-5)
    np.testing.assert_allclose(np.array(u.body_com), np.array(m.body_com), atol=1e-7)
    np.testing.assert_allclose(np.array(u.body_inertia), np.array(m.body_inertia), rtol=1e-6, atol=1e-10)
    # base: box + head + arms of robot.toml, COM 0.218571 m above the base origin (MJCF value)
    assert u.body_com[0][2] == pytest.approx(0.218571, abs=1e-6)


def test_usd_shapes_match_mjcf_by_name(builders):
    u, m = builders["usd"], builders["mjcf"]

    def shapes(b):
        return {tail(lbl): (int(b.shape_type[i]), tail(b.body_label[b.shape_body[i]]), np.array(b.shape_scale[i]),
                            np.array(b.shape_transform[i]), b.shape_material_mu[i])
                for i, lbl in enumerate(b.shape_label)}

    su, sm = shapes(u), shapes(m)
    assert sorted(su) == sorted(sm) and len(su) == 12
    for name, (t, body, scale, xf, mu) in sm.items():
        tu, bu, scu, xfu, muu = su[name]
        assert (tu, bu) == (t, body), name
        np.testing.assert_allclose(scu, scale, atol=1e-6, err_msg=name)
        np.testing.assert_allclose(xfu, xf, atol=1e-6, err_msg=name)
        assert muu == pytest.approx(mu), name
    assert su["left_foot"][2] == pytest.approx([0.11, 0.045, 0.015])  # half extents of robot.toml foot_size


def test_loader_rejects_bad_input(tmp_path):
    with pytest.raises(ValueError, match="kind"):
        load_robot_builder("urdf")
    with pytest.raises(ValueError, match="not found"):
        load_robot_builder("usd", tmp_path / "missing.usda")
    assert robot_asset_path("usd") == USDA
    swapped = ["/r/joints/root", "/r/joints/left_hip_roll", "/r/joints/left_hip_pitch"]
    with pytest.raises(ValueError, match="expected order"):
        check_joint_order(SimpleNamespace(joint_label=swapped))


# ---------------------------------------------------------------- the simulated robot
def _solver(builder):
    import newton

    scene = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(scene)
    scene.replicate(builder, 1)
    scene.add_ground_plane()
    model = scene.finalize(device="cpu")
    solver = newton.solvers.SolverMuJoCo(model, solver="newton", integrator="implicitfast", cone="pyramidal",
                                         iterations=10, ls_iterations=10, njmax=80, nconmax=40)
    return model, solver


@pytest.fixture(scope="module")
def sims(builders):
    p = load_robot_params()
    q0 = [p.default_angle(s, j) for s in LEG_NAMES for j in JOINT_NAMES]
    out = {}
    for kind, b in builders.items():
        b.joint_q[:3] = [0.0, 0.0, standing_height(p) + 0.002]
        b.joint_q[3:7] = [0.0, 0.0, 0.0, 1.0]
        b.joint_q[7:] = q0
        out[kind] = _solver(b)
    return out


def _geom_name(mj, i: int) -> str:
    import mujoco

    return tail(mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_GEOM, i) or "").rsplit("_", 1)[0]


@pytest.mark.slow
def test_usd_and_mjcf_give_the_same_mujoco_model(sims):
    a, b = sims["mjcf"][1].mj_model, sims["usd"][1].mj_model
    for field in ("body_mass", "body_inertia", "body_ipos", "body_iquat", "body_pos", "body_quat", "body_parentid",
                  "jnt_type", "jnt_axis", "jnt_range", "jnt_limited", "jnt_solref", "jnt_solimp", "dof_damping",
                  "dof_armature", "dof_frictionloss"):
        np.testing.assert_allclose(getattr(b, field), getattr(a, field), atol=1e-6, err_msg=field)
    ga = [_geom_name(a, i) for i in range(a.ngeom)]
    gb = [_geom_name(b, i) for i in range(b.ngeom)]
    assert sorted(ga) == sorted(gb)
    perm = [gb.index(n) for n in ga]
    for field in ("geom_type", "geom_size", "geom_pos", "geom_quat", "geom_bodyid", "geom_friction", "geom_condim",
                  "geom_solref", "geom_solimp", "geom_margin"):
        np.testing.assert_allclose(getattr(b, field)[perm], getattr(a, field), atol=1e-6, err_msg=field)

    def contact_pairs(mj, names):
        excluded = {(int(s) >> 16, int(s) & 0xFFFF) for s in mj.exclude_signature[: mj.nexclude]}
        pairs = set()
        for i in range(mj.ngeom):
            for j in range(i + 1, mj.ngeom):
                bi, bj = int(mj.geom_bodyid[i]), int(mj.geom_bodyid[j])
                types = (mj.geom_contype[i] & mj.geom_conaffinity[j]) or (mj.geom_contype[j] & mj.geom_conaffinity[i])
                # MuJoCo drops parent-child contacts (filterparent) except those with the world body
                adjacent = 0 not in (bi, bj) and (mj.body_parentid[bi] == bj or mj.body_parentid[bj] == bi)
                if bi != bj and types and (min(bi, bj), max(bi, bj)) not in excluded and not adjacent:
                    pairs.add(tuple(sorted((names[i], names[j]))))
        return pairs

    pa, pb = contact_pairs(a, ga), contact_pairs(b, gb)
    assert pa == pb
    assert len(pa) == 12 and all("ground_plane" in pair for pair in pa)  # the feet etc. touch only the ground


def _stand(model, solver, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """Base height (m) per 5 ms step and final joint_q under the P-mode chain holding the default pose."""
    import newton
    import warp as wp

    from legged_tendon.actuator.spec import ActuatorSpec, ChainUse
    from legged_tendon.actuator.warp_chain import WarpChain
    from legged_tendon.assets.actuator_params import load_actuator_params

    p = load_robot_params()
    q0 = tuple(p.default_angle("left", j) for j in JOINT_NAMES)
    use = ChainUse(control_type="P", default_q=q0, kp=(500.0,) * 5, kd=(10.0,) * 5)
    chain = WarpChain(ActuatorSpec.build(load_actuator_params(ROBOT_DIR / "actuators.toml"), use), 1, device="cpu",
                      dt=0.005)
    state, control = model.state(), model.control()
    newton.eval_fk(model, state.joint_q, state.joint_qd, state)
    q = state.joint_q.reshape((1, 17))[:, 7:]
    qd = state.joint_qd.reshape((1, 16))[:, 6:]
    jf = control.joint_f.reshape((1, 16))[:, 6:]
    actions = wp.zeros((1, 10), dtype=float, device="cpu")
    heights = []
    for _ in range(round(seconds / 0.005)):
        chain.step(q, qd, actions, jf)
        solver.step(state, state, control, None, 0.005)
        heights.append(float(state.joint_q.numpy()[2]))
    return np.array(heights), state.joint_q.numpy()


@pytest.mark.slow
def test_usd_robot_stands_like_the_mjcf(sims):
    z0 = standing_height(load_robot_params()) + 0.002
    h_usd, q_usd = _stand(*sims["usd"], seconds=1.5)
    h_mjcf, q_mjcf = _stand(*sims["mjcf"], seconds=1.5)
    assert np.all(np.abs(h_usd - z0) < 0.05), f"USD robot left the stance: heights {h_usd.min()}..{h_usd.max()} m"
    np.testing.assert_allclose(h_usd, h_mjcf, atol=1e-4)
    np.testing.assert_allclose(q_usd, q_mjcf, atol=1e-4)
