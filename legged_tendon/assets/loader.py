"""Load the generated robot asset (MJCF or USD) into a Newton ``ModelBuilder``.

Both files import to the same model (bodies, joint order, limits, inertials, shapes); the only
difference Newton leaves is the free joint's label: the MJCF names it ``root``, while for USD
Newton adds an unnamed free joint to the base (a free-floating base has no joint prim), so it is
relabelled ``<root prim>/joints/root`` here. DOF order is checked against
``mjcf_writer.joint_names()`` for both kinds (Newton's default depth-first joint ordering keeps
the authored left-leg-then-right-leg order; a ValueError is raised if that ever changes).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from legged_tendon.assets.mjcf_writer import FLOOR_NAME, joint_names
from legged_tendon.assets.robot_params import robot_dir

KINDS = {"mjcf": ".xml", "usd": ".usda"}


def robot_asset_path(kind: str = "mjcf", robot: str = "tendon_biped") -> Path:
    """Path of a robot's generated asset: ``<robot>.xml`` (mjcf) or ``<robot>.usda`` (usd)."""
    if kind not in KINDS:
        raise ValueError(f"kind: expected one of {sorted(KINDS)}, got {kind!r}")
    return robot_dir(robot) / f"{robot}{KINDS[kind]}"


def load_robot_builder(kind: str = "mjcf", path: str | Path | None = None, *, robot: str = "tendon_biped",
                       builder: Any = None, enable_self_collisions: bool = False) -> Any:
    """A ``newton.ModelBuilder`` holding one robot (free-floating base, no ground).

    Args:
        kind: "mjcf" or "usd".
        path: asset file (default: the generated file of ``robot``).
        robot: robot folder name under resources/robots (used when ``path`` is None).
        builder: builder to add to (default: a new one with SolverMuJoCo's custom attributes).
        enable_self_collisions: collisions between the robot's own bodies (off, as in training).

    Returns:
        The builder; joint 0 is the free joint, DOFs 6.. follow ``mjcf_writer.joint_names()``.
    """
    import newton

    if kind not in KINDS:
        raise ValueError(f"kind: expected one of {sorted(KINDS)}, got {kind!r}")
    path = Path(path) if path is not None else robot_asset_path(kind, robot)
    if not path.exists():
        raise ValueError(f"{path}: robot asset not found (run python -m legged_tendon.assets.generate)")
    if builder is None:
        builder = newton.ModelBuilder()
        newton.solvers.SolverMuJoCo.register_custom_attributes(builder)
    first_joint = builder.joint_count
    if kind == "mjcf":
        builder.add_mjcf(str(path), ignore_names=[FLOOR_NAME], enable_self_collisions=enable_self_collisions)
    else:
        result = builder.add_usd(str(path), enable_self_collisions=enable_self_collisions)
        _label_usd_free_joint(builder, first_joint, result)
    check_joint_order(builder, first_joint)
    return builder


def _label_usd_free_joint(builder: Any, first_joint: int, result: dict) -> None:
    """Give the free joint Newton adds to the USD base the MJCF's name ``root``."""
    import newton

    known = set(result.get("path_joint_map", {}).values())
    for j in range(first_joint, builder.joint_count):
        if builder.joint_type[j] == newton.JointType.FREE and j not in known:
            base_path = builder.body_label[builder.joint_child[j]]
            builder.joint_label[j] = f"{base_path.rsplit('/', 1)[0]}/joints/root"


def check_joint_order(builder: Any, first_joint: int = 0) -> list[str]:
    """Joint names (label tails) from ``first_joint`` on; ValueError unless they are
    ``root`` followed by ``mjcf_writer.joint_names()``."""
    names = [lbl.rsplit("/", 1)[-1] for lbl in builder.joint_label[first_joint:]]
    expected = ["root", *joint_names()]
    if names != expected:
        raise ValueError(f"robot joints: expected order {expected}, Newton imported {names}")
    return names
