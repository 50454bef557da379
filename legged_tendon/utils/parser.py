"""The command-line parser of every entry point: one-line errors, and one flag style.

Flags are spelled with underscores where legged_gym does (``--num_envs``, ``--max_iterations``,
``--load_run``) and with hyphens elsewhere (``--sensor-delay``, ``--per-joint``); every long flag is
accepted in either spelling (``--num-envs`` = ``--num_envs``, ``--sensor_delay`` = ``--sensor-delay``),
so a user never has to remember which tool uses which. ``--help`` lists each flag once, as defined.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr (``<prog>: error: <message>``, exit status 2; the
    usage block is in ``--help``) and whose long flags take ``-`` and ``_`` interchangeably. Subcommand parsers
    made by ``add_subparsers`` are of this class too."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {' '.join(str(message).split())}\n")

    def _spelling(self) -> dict[str, str]:
        """Alternative spelling -> the flag as defined (only where the other spelling is not a flag itself)."""
        known = set(self._option_string_actions)
        out = {}
        for flag in known:
            if not flag.startswith("--"):
                continue
            for alt in ("--" + flag[2:].replace("_", "-"), "--" + flag[2:].replace("-", "_")):
                if alt != flag and alt not in known:
                    out[alt] = flag
        return out

    def parse_known_args(self, args: Sequence[str] | None = None, namespace=None):
        if args is not None:
            spelling = self._spelling()
            fixed = []
            for i, a in enumerate(args):
                if a == "--":  # everything after it is positional
                    fixed.extend(args[i:])
                    break
                name, eq, value = a.partition("=")
                fixed.append(spelling[name] + eq + value if a.startswith("--") and name in spelling else a)
            args = fixed
        return super().parse_known_args(args, namespace)
