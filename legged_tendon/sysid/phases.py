"""Phase labels of a jumping log (stance, take-off, flight, landing) from contacts and base velocity.

    flight     no foot in contact
    take-off   in contact, base moving up faster than ``v_up`` (m/s), within ``window`` s before a flight
    landing    in contact, within ``window`` s after a flight
    stance     every other sample in contact
Logs without a ``contact`` channel (scripted excitation) get the single phase "all".
"""

from __future__ import annotations

import numpy as np

PHASES = ("stance", "take-off", "flight", "landing")


def phase_labels(contact: np.ndarray | None, base_vz: np.ndarray | None, dt: float, window: float = 0.3,
                 v_up: float = 0.2) -> np.ndarray:
    """(T,) array of phase names (dtype object); "all" everywhere if there is no contact channel."""
    if contact is None:
        return np.full(0 if base_vz is None else base_vz.shape[0], "all", dtype=object)
    T = contact.shape[0]
    ground = contact.max(axis=1) > 0.5
    labels = np.where(ground, "stance", "flight").astype(object)
    n = max(1, round(window / dt))
    air = np.flatnonzero(~ground)
    if air.size:
        starts = air[np.r_[True, np.diff(air) > 1]]
        ends = air[np.r_[np.diff(air) > 1, True]]
        vz = np.zeros(T) if base_vz is None else base_vz
        for s in starts:
            lo = max(0, s - n)
            seg = np.arange(lo, s)
            up = seg[ground[seg] & (vz[seg] > v_up)]
            labels[up] = "take-off"
        for e in ends:
            seg = np.arange(e + 1, min(T, e + 1 + n))
            labels[seg[ground[seg]]] = "landing"
    return labels
