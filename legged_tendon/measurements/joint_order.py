"""A log's joints in the robot's order: per-joint columns are taken by name, not by position.

A robot's logger may write its joints in any order (alphabetically, right leg first, ...). The replays
need the robot's order (the coupling matrix and the parameter file are per leg, joint by joint), so
:func:`to_robot_order` permutes every per-joint channel (the schema's ``"D"`` channels and the ``x_``
extras of the same width) into that order by joint name. A log of whole legs only (a one-leg test stand)
is kept in the robot's order of those legs. Columns of joints the parameter file does not model (a waist, arms)
are left out, with a note, when the robot's joints among them form whole legs.

A logger's namespace in front of the names (``robot/left_knee_pitch``, ``rp:left_knee_pitch``,
``biped.left_knee_pitch``) is recognised: when every name ends, after a separator (``/ : . - _``), in
exactly one robot joint name, the columns are matched by that suffix (with a note saying so). Names that
are not the robot's at all (another naming scheme) are taken in the robot's order, with a warning; names
of which some are the robot's and some are not are an error naming the strangers unless the robot's among
them are whole legs (a typo leaves its leg incomplete, so it is never taken for another joint).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from legged_tendon.measurements.log import Log
from legged_tendon.measurements.schema import CHANNELS, LogError, is_extra

SEPARATORS = "/:.-_"  # characters that may end a logger's namespace in front of a joint name


def match_by_suffix(names: Sequence[str], robot: Sequence[str]) -> list[str | None]:
    """For each of ``names``, the robot joint name it ends with after a separator (``robot/left_knee_pitch`` ->
    ``left_knee_pitch``; of two such endings the longer), or None where there is none or two of equal length."""
    out: list[str | None] = []
    for name in names:
        hits = [r for r in robot if name.endswith(r) and len(name) > len(r) and name[-len(r) - 1] in SEPARATORS]
        longest = [h for h in hits if len(h) == max(map(len, hits), default=0)]
        out.append(longest[0] if len(longest) == 1 else None)
    return out


def to_robot_order(log: Log, robot_names: Sequence[str], joints_per_leg: int, source: str = "",
                   strict: bool = False) -> tuple[Log, str | None]:
    """(log with its per-joint channels in the robot's order, warning or None).

    Args:
        log: the log (not modified).
        robot_names: the robot's joint names in its order (legs one after another).
        joints_per_leg: joints per leg of ``robot_names``.
        source: name at the start of messages.
        strict: names that are not the robot's are an error (else: all of them foreign: taken by position, with
            a warning; some: their columns left out, with a note, where the others are whole legs).

    Raises:
        LogError: some names are the robot's and some are not and the robot's are not whole legs, a leg is
            incomplete, or (``strict``) a name is not the robot's.
    """
    src = source or str(log.meta.get("source", "log"))
    names = list(log.joint_names)
    robot = list(robot_names)
    if names == robot[: len(names)] and len(names) % joints_per_leg == 0:
        return log, None
    index = {n: i for i, n in enumerate(robot)}
    strangers = [n for n in names if n not in index]
    suffixed = match_by_suffix(names, robot) if len(strangers) == len(names) else [None]
    notes = []
    if any(suffixed):  # a logger's namespace: every name must then end in a robot joint name, each in another
        unmatched = [n for n, m in zip(names, suffixed) if m is None]
        matched = [m for m in suffixed if m is not None]
        if len(set(matched)) < len(matched) or (unmatched and (strict or not _whole_legs(matched, index, joints_per_leg))):
            raise LogError(f"{src}: joint name(s) {unmatched or names} do not end in distinct joint names of the "
                           f"robot (its joints: {', '.join(robot)})")
        first = next(k for k, m in enumerate(suffixed) if m is not None)
        notes.append(f"{src}: joint names matched to the robot's by their ending ({names[first]!r} -> "
                     f"{suffixed[first]!r}, ...)")
        names = [str(m) if m is not None else n for n, m in zip(names, suffixed)]
        log = Log(dict(log.channels), {**log.meta, "joint_names": names})
        strangers = unmatched
    if strangers and len(strangers) == len(names):
        if strict:
            raise LogError(f"{src}: joint name(s) {strangers} are not joints of the robot (its joints: "
                           f"{', '.join(robot)})")
        return log, (f"{src}: joint names {names[:2]}... are not the robot's ({robot[0]}, {robot[1]}, ...): the "
                     f"columns are taken in the robot's order")
    if strangers:  # other joints of the robot (a waist, arms): left out where the rest are whole legs
        kept = [k for k, n in enumerate(names) if n in index]
        if strict or not _whole_legs([names[k] for k in kept], index, joints_per_leg):
            raise LogError(f"{src}: joint name(s) {strangers} are not joints of the robot (its joints: "
                           f"{', '.join(robot)})")
        notes.append(f"{src}: left out {len(strangers)} joint column(s) that the parameter file does not model: "
                     f"{', '.join(strangers)}")
        log = permute_joints(log, kept, [names[k] for k in kept])
        names = list(log.joint_names)
    note = "; ".join(notes) or None
    order = sorted(range(len(names)), key=lambda k: index[names[k]])
    legs = {index[n] // joints_per_leg for n in names}
    missing = [robot[leg * joints_per_leg + j] for leg in sorted(legs) for j in range(joints_per_leg)
               if robot[leg * joints_per_leg + j] not in names]
    if missing:
        need = f"all {len(robot)} joints" if joints_per_leg == len(robot) else f"whole legs of {joints_per_leg} joints"
        raise LogError(f"{src}: joint(s) {missing} missing (the replay needs {need})")
    expect = [robot[leg * joints_per_leg + j] for leg in sorted(legs) for j in range(joints_per_leg)]
    if names == expect:
        return log, note
    return permute_joints(log, order, expect), note


def _whole_legs(names: Sequence[str], index: dict[str, int], joints_per_leg: int) -> bool:
    """The robot joint ``names`` (distinct) are whole legs: every joint of each leg they touch, none twice."""
    legs = {index[n] // joints_per_leg for n in names}
    return len(set(names)) == len(names) == len(legs) * joints_per_leg


def permute_joints(log: Log, perm: Sequence[int], names: Sequence[str]) -> Log:
    """``log`` with column ``perm[k]`` of every per-joint channel (the schema's ``"D"`` channels and the
    ``x_`` extras of that width) moved to column k, and ``names`` as its joint names (not modified)."""
    idx = np.asarray(perm, dtype=int)
    D = len(log.joint_names)
    chans = {}
    for name, arr in log.channels.items():
        spec = CHANNELS.get(name)
        per_joint = (spec is not None and spec.width == "D") or (is_extra(name) and arr.ndim == 2 and arr.shape[1] == D)
        chans[name] = arr[:, idx] if per_joint else arr
    return Log(chans, {**log.meta, "joint_names": list(names)})
