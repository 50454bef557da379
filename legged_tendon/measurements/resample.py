"""Putting streams with their own stamps onto one common time base (used by the MCAP reader).

Rules: the base is one stream's stamps; it is cropped to the span every other stream covers (no
extrapolation); each other stream is then interpolated onto it, ``"linear"`` (per column) or
``"previous"`` (zero-order hold: the latest sample at or before the base time, for flags such as
contact). Quaternions (x, y, z, w) are made sign-continuous and interpolated spherically (scipy's Slerp).
"""

from __future__ import annotations

import numpy as np

from legged_tendon.measurements.schema import LogError

INTERP_MODES = ("linear", "previous")


def check_stamps(stamps_ns: np.ndarray, what: str, min_samples: int) -> None:
    """LogError if a stream has fewer than ``min_samples`` or non-increasing stamps."""
    n = stamps_ns.shape[0]
    if n < min_samples:
        raise LogError(f"{what}: {n} message(s), need at least {min_samples} to interpolate onto the time base")
    bad = np.flatnonzero(np.diff(stamps_ns) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise LogError(f"{what}: stamps not strictly increasing at message {i} ({stamps_ns[i]} ns after "
                       f"{stamps_ns[i - 1]} ns)")


def overlap_mask(base_ns: np.ndarray, spans_ns: list[tuple[int, int, str]], what: str) -> np.ndarray:
    """Base samples inside every (first, last) span; LogError if none are."""
    keep = np.ones(base_ns.shape[0], dtype=bool)
    for lo, hi, _ in spans_ns:
        keep &= (base_ns >= lo) & (base_ns <= hi)
    if not keep.any():
        names = ", ".join(n for _, _, n in spans_ns)
        raise LogError(f"{what}: the time base does not overlap the span of {names}")
    return keep


def continuous_quat(q: np.ndarray) -> np.ndarray:
    """Flip signs so consecutive quaternions have a non-negative dot product (same rotation)."""
    out = np.array(q, dtype=np.float64, copy=True)
    for k in range(1, out.shape[0]):
        if float(out[k] @ out[k - 1]) < 0.0:
            out[k] = -out[k]
    return out


def interpolate(t_src: np.ndarray, values: np.ndarray, t_dst: np.ndarray, mode: str,
                quaternion: bool = False) -> np.ndarray:
    """Values (N, W) at strictly increasing times ``t_src`` (N,) resampled at ``t_dst`` (M,), which
    must lie within [t_src[0], t_src[-1]]. Times in s."""
    if mode not in INTERP_MODES:
        raise LogError(f"interp must be one of {', '.join(INTERP_MODES)}, got {mode!r}")
    if mode == "previous":
        idx = np.searchsorted(t_src, t_dst, side="right") - 1
        return values[np.clip(idx, 0, t_src.shape[0] - 1)].copy()
    if not quaternion:
        return np.stack([np.interp(t_dst, t_src, values[:, j]) for j in range(values.shape[1])], axis=1)
    # unit quaternions (x, y, z, w): spherical linear interpolation (scipy's Slerp, constant angular rate
    # between samples), signs kept continuous with the source (q and -q are the same rotation)
    from scipy.spatial.transform import Rotation, Slerp

    src = continuous_quat(values)
    out = Slerp(t_src, Rotation.from_quat(src))(t_dst).as_quat()
    near = src[np.clip(np.searchsorted(t_src, t_dst, side="right") - 1, 0, t_src.shape[0] - 1)]
    out[np.einsum("ij,ij->i", out, near) < 0.0] *= -1.0
    return out
