"""Measurement logs of the model-validation workbench: one schema for simulated rollouts, generated
data and hardware measurements (per-sample channels in SI units plus a metadata dict), readers and
writers for NPZ, CSV (+ JSON sidecar), HDF5 and Parquet, a reader for MCAP (with a topic map), and
validation with one-line errors. See ``docs/log_schema.md``.

Example (``t``: (T,) s, ``q``: (T, 10) rad)::

    from legged_tendon.measurements import Log, make_meta, read_log, write_log
    log = Log({"time": t, "q": q}, make_meta("tendon_biped", rate_hz=50.0))
    write_log(log, "run.npz")
    log2 = read_log("run.npz", required=["q"])
"""

from legged_tendon.measurements.io import read_log, write_log
from legged_tendon.measurements.io_csv import LogWarning
from legged_tendon.measurements.log import Log
from legged_tendon.measurements.schema import (
    BIPED_JOINT_NAMES,
    CHANNELS,
    CTRL_Q,
    CTRL_QD,
    DEFAULT_CONVENTIONS,
    REPLAY_INVALID,
    SCHEMA_VERSION,
    ChannelSpec,
    LogError,
    complete_meta,
    make_meta,
)
from legged_tendon.measurements.validate import validate_log, validate_meta

__all__ = [
    "BIPED_JOINT_NAMES",
    "CHANNELS",
    "CTRL_Q",
    "CTRL_QD",
    "DEFAULT_CONVENTIONS",
    "SCHEMA_VERSION",
    "ChannelSpec",
    "Log",
    "LogError",
    "LogWarning",
    "REPLAY_INVALID",
    "complete_meta",
    "make_meta",
    "read_log",
    "validate_log",
    "validate_meta",
    "write_log",
]
