"""The in-memory log: channels (float64 arrays on one time base) plus metadata.

A :class:`Log` owns its arrays: the constructor copies what it is given and every helper that returns
a new Log copies again, so no Log ever shares (and mutates) the arrays of another. Structure is checked
lightly here (numeric, 1-D time, 2-D channels); the schema checks live in :func:`validate_log`.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from legged_tendon.measurements.schema import LogError


def _as_channel(name: str, value: Any) -> np.ndarray:
    """A float64 copy of one channel: (T,) for ``time``, (T, width) otherwise ((T,) becomes (T, 1))."""
    try:
        arr = np.array(value, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as exc:
        raise LogError(f"channel {name!r}: not numeric ({exc})") from None
    if name == "time":
        if arr.ndim != 1:
            raise LogError(f"channel 'time': expected a 1-D array (T,), got shape {arr.shape}")
        return arr
    if arr.ndim == 1:
        arr = arr.reshape(-1, 1)
    if arr.ndim != 2:
        raise LogError(f"channel {name!r}: expected a 2-D array (T, width), got shape {arr.shape}")
    return arr


@dataclass(eq=False)
class Log:
    """A measurement or rollout log.

    Attributes:
        channels: name -> float64 array; ``"time"`` is (T,) in s, every other channel (T, width) in the
            unit of ``CHANNELS[name]`` (SI).
        meta: JSON-serialisable metadata (robot, rate_hz, joint_names, source, conventions, units, ...).
    """

    channels: dict[str, np.ndarray]
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.channels, Mapping):
            raise LogError(f"channels must be a dict of arrays, got {type(self.channels).__name__}")
        if not isinstance(self.meta, Mapping):
            raise LogError(f"meta must be a dict, got {type(self.meta).__name__}")
        chans: dict[str, np.ndarray] = {}
        for name, value in self.channels.items():
            if not isinstance(name, str) or not name:
                raise LogError(f"channel names must be non-empty strings, got {name!r}")
            chans[name] = _as_channel(name, value)
        self.channels = chans
        self.meta = copy.deepcopy(dict(self.meta))

    # ----------------------------------------------------------------------------------- accessors
    def __contains__(self, name: object) -> bool:
        return name in self.channels

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.channels[name]
        except KeyError:
            raise LogError(f"log has no channel {name!r} (has: {', '.join(self.channels)})") from None

    @property
    def time(self) -> np.ndarray:
        """Sample times (T,), s."""
        return self["time"]

    @property
    def num_samples(self) -> int:
        """T, the number of samples (length of ``time``)."""
        return int(self.time.shape[0])

    @property
    def rate_hz(self) -> float:
        """Nominal sample rate from the metadata, Hz."""
        if "rate_hz" not in self.meta:
            raise LogError("metadata has no 'rate_hz'")
        return float(self.meta["rate_hz"])

    @property
    def joint_names(self) -> list[str]:
        """The D joint names in column order (from the metadata)."""
        if "joint_names" not in self.meta:
            raise LogError("metadata has no 'joint_names'")
        return list(self.meta["joint_names"])

    @property
    def num_joints(self) -> int:
        """D = len(joint_names)."""
        return len(self.joint_names)

    @property
    def duration(self) -> float:
        """time[-1] - time[0], s (0 for fewer than two samples)."""
        t = self.time
        return float(t[-1] - t[0]) if t.shape[0] > 1 else 0.0

    def joint(self, channel: str, joint_name: str) -> np.ndarray:
        """One joint's column (T,) of a per-joint channel (a copy)."""
        names = self.joint_names
        if joint_name not in names:
            raise LogError(f"unknown joint {joint_name!r} (joints: {', '.join(names)})")
        return self[channel][:, names.index(joint_name)].copy()

    # ------------------------------------------------------------------------------- derived logs
    def copy(self) -> Log:
        """A deep copy (arrays and metadata)."""
        return Log(self.channels, self.meta)

    def slice(self, t0: float | None = None, t1: float | None = None) -> Log:
        """The samples with ``t0 <= time < t1`` (``None`` = unbounded) as a new Log (copied arrays).

        Times are kept as they are (not shifted to start at 0). LogError if the window is empty.
        """
        t = self.time
        lo = -np.inf if t0 is None else float(t0)
        hi = np.inf if t1 is None else float(t1)
        if not lo < hi:
            raise LogError(f"slice: t0 = {t0} must be smaller than t1 = {t1}")
        keep = (t >= lo) & (t < hi)
        if not keep.any():
            span = f"{t[0]:.6g}..{t[-1]:.6g} s" if t.size else "no samples"
            raise LogError(f"slice: window [{t0}, {t1}) s contains no samples (log spans {span})")
        chans = {}
        for name, arr in self.channels.items():
            if arr.shape[0] != t.shape[0]:
                raise LogError(f"slice: channel {name!r} has {arr.shape[0]} samples, time has {t.shape[0]}")
            chans[name] = arr[keep]
        return Log(chans, self.meta)

    def subset(self, channels: Iterable[str]) -> Log:
        """A new Log with ``time`` and the named channels only (copied arrays, same metadata)."""
        names = [str(c) for c in ([channels] if isinstance(channels, str) else channels)]
        missing = [n for n in names if n not in self.channels]
        if missing:
            raise LogError(f"subset: log has no channel(s) {', '.join(map(repr, missing))}")
        keep = ["time"] + [n for n in names if n != "time"]
        return Log({n: self.channels[n] for n in keep if n in self.channels}, self.meta)

    def with_channels(self, updates: Mapping[str, Any], meta_updates: Mapping[str, Any] | None = None) -> Log:
        """A new Log with channels added or replaced (and optionally metadata keys updated)."""
        chans: dict[str, Any] = dict(self.channels)
        chans.update(updates)
        meta = copy.deepcopy(self.meta)
        if meta_updates:
            meta.update(copy.deepcopy(dict(meta_updates)))
        return Log(chans, meta)

    def __repr__(self) -> str:
        t = self.channels.get("time")
        n = "?" if t is None else t.shape[0]
        return (f"Log(robot={self.meta.get('robot')!r}, samples={n}, "
                f"channels=[{', '.join(self.channels)}])")
