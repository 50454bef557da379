"""Warp's console output for the command-line entry points."""

from __future__ import annotations

import os

VERBOSE_VAR = "LEGGED_TENDON_WARP_VERBOSE"


def quiet_warp() -> None:
    """Set Warp's log level to warnings: no init banner and no per-module "Module ... load" lines (one per
    kernel module, ~50 on a first run). ``$LEGGED_TENDON_WARP_VERBOSE=1`` keeps Warp's default output."""
    if os.environ.get(VERBOSE_VAR, "").strip() not in ("", "0"):
        return
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
