"""A real robot's log made fit for the replays, in one order shared by every reader of the workbench.

1. repeated samples (a logger that wrote one twice) left out (``repeats``);
2. wrapped single-turn encoder columns unwrapped (``spikes.unwrap_encoders``);
3. isolated spikes set to NaN (``spikes.blank_spikes``);
4. NaN/inf samples (dropouts and the spikes) filled by interpolation, with the mask of their rows
   (``dropouts.fill_dropouts``), which the fits leave out together with the samples around them.

The input log is never modified.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from legged_tendon.measurements.dropouts import fill_dropouts
from legged_tendon.measurements.log import Log
from legged_tendon.measurements.repeats import drop_repeated_samples
from legged_tendon.measurements.spikes import blank_spikes, unwrap_encoders


@dataclass(frozen=True)
class Cleaned:
    """The result of :func:`clean_log`.

    Attributes:
        log: the filled log (no NaN/inf left).
        unfilled: the log before filling (NaN where a dropout or a spike was), for describing them.
        dropped: (T,) bool, rows that held a dropout or a spike.
        repeats: number of repeated samples left out.
        notes: one-line notes (wraps, spikes) for the user.
    """

    log: Log
    unfilled: Log
    dropped: np.ndarray
    repeats: int
    notes: tuple[str, ...]


def clean_log(log: Log, source: str = "") -> Cleaned:
    """Steps 1-4 of the module on ``log``; ``LogError`` from the dropout step (too much missing)."""
    src = source or str(log.meta.get("source", "log"))
    log, repeats = drop_repeated_samples(log)
    log, wrap = unwrap_encoders(log, src)
    log, spikes = blank_spikes(log, src)
    filled, dropped = fill_dropouts(log, src)
    return Cleaned(filled, log, dropped, repeats, tuple(n for n in (wrap, spikes) if n))
