"""Several experiments as one log: the workbench fits and validates on all of them at once.

A robot is measured in several runs (one joint excited after the other, a crouch, a jump, a day apart).
:func:`concat_logs` puts them one after another on one time axis, each run starting ``PAUSE_S`` after the
previous one ended. The step between two runs is then a gap (``measurements.gaps``), so the replays leave
the samples around it out of their fits as around a logger pause, and no chain memory or velocity
filter carries one run's state into the next; the held-out blocks come from every run.

Rules: the runs share the robot, the sample rate (within 1e-6) and the set of joints (each run's
per-joint columns are taken by name into the first run's order); conventions and the sensor pipeline of
the metadata must agree. Channels that not every run has are left out, with a note. The inputs are
never modified.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from legged_tendon.measurements.log import Log
from legged_tendon.measurements.joint_order import permute_joints
from legged_tendon.measurements.schema import LogError

PAUSE_S = 1.0  # s from the end of one run to the start of the next on the joined time axis
MUST_AGREE = ("conventions", "sensor_pipeline")  # metadata that changes how a run is replayed


def _in_order(log: Log, names: list[str], src: str, first: str) -> Log:
    """``log`` with its per-joint columns in the order ``names`` (its own joint names, permuted)."""
    own = list(log.joint_names)
    if own == names:
        return log
    if sorted(own) != sorted(names):
        extra, missing = sorted(set(own) - set(names)), sorted(set(names) - set(own))
        raise LogError(f"{src}: joints differ from {first}'s (only here: {extra or 'none'}; only there: "
                       f"{missing or 'none'})")
    return permute_joints(log, [own.index(n) for n in names], names)


def concat_logs(logs: Sequence[Log], sources: Sequence[str], pause_s: float = PAUSE_S) -> tuple[Log, str | None]:
    """(one log of the runs ``logs`` one after another, a note on channels left out or None).

    Args:
        logs: the runs (at least one); a single run is returned as it is.
        sources: a name per run for messages (its file).
        pause_s: s between the end of one run and the start of the next on the joined time axis.

    Raises:
        LogError: the runs differ in robot, rate, joints, conventions or sensor pipeline (naming the run
            and what differs), or share no channel besides time.
    """
    if len(logs) != len(sources) or not logs:
        raise ValueError("concat_logs: one source name per log, at least one log")
    if len(logs) == 1:
        return logs[0], None
    first, src0 = logs[0], sources[0]
    names = list(first.joint_names)
    runs = [first]
    for log, src in zip(logs[1:], sources[1:]):
        for key in ("robot",) + MUST_AGREE:
            if log.meta.get(key) != first.meta.get(key):
                raise LogError(f"{src}: metadata {key!r} is {log.meta.get(key)!r}, {src0} has "
                               f"{first.meta.get(key)!r} (runs joined into one log must agree)")
        if abs(log.rate_hz - first.rate_hz) > 1e-6 * first.rate_hz:
            raise LogError(f"{src}: rate_hz {log.rate_hz:g} Hz, {src0} has {first.rate_hz:g} Hz (resample one "
                           "run first)")
        runs.append(_in_order(log, names, src, src0))
    common = [c for c in first.channels if all(c in r.channels for r in runs)]
    left_out = sorted({c for r in runs for c in r.channels} - set(common))
    if common == ["time"]:
        raise LogError(f"{' + '.join(sources)}: the runs share no channel besides time")
    chans: dict[str, np.ndarray] = {}
    times, t_next = [], 0.0
    for r in runs:
        t = np.asarray(r.time, dtype=np.float64)
        times.append(t - t[0] + t_next)
        t_next = float(times[-1][-1]) + float(pause_s)
    chans["time"] = np.concatenate(times)
    for c in common:
        if c != "time":
            chans[c] = np.concatenate([np.asarray(r.channels[c], dtype=np.float64) for r in runs], axis=0)
    segments = [{"source": s, "start_s": float(t[0]), "samples": int(t.size)} for s, t in zip(sources, times)]
    units = first.meta.get("units")
    meta = {**first.meta, "source": " + ".join(sources), "segments": segments}
    if isinstance(units, dict):
        meta["units"] = {k: v for k, v in units.items() if k in chans}
    note = (f"{' + '.join(sources)}: channel(s) {', '.join(left_out)} not in every run, left out" if left_out
            else None)
    return Log(chans, meta), note
