"""Model-validation workbench:  python legged_tendon/scripts/workbench.py {generate,compare,diagnose,refit,report,coverage} ...

    python legged_tendon/scripts/workbench.py generate --effect coulomb_viscous --joint left_knee_pitch --out log.npz
    python legged_tendon/scripts/workbench.py report --log log.npz --robot tendon_biped --out report/
    python legged_tendon/scripts/workbench.py compare --backend newton --log rollout.npz --k 20

See docs/workbench.md; the logic lives in legged_tendon.sysid (this file only dispatches). ``compare
--backend newton`` (whole robot, k-step multiple shooting in Newton) goes to ``sysid.newton_cli``;
``compare --backend actuator`` is the same as ``compare`` without ``--backend``.
"""

from __future__ import annotations

import sys


def _has_backend(argv: list[str]) -> bool:
    return bool(argv) and argv[0] == "compare" and any(a == "--backend" or a.startswith("--backend=") for a in argv)


def main(argv: list[str] | None = None) -> int:
    from legged_tendon.utils.warp_log import quiet_warp

    quiet_warp()  # Warp at warnings: no banner, no module-load lines
    args = list(sys.argv[1:] if argv is None else argv)
    if _has_backend(args):
        from legged_tendon.sysid.newton.cli import main as compare_main

        try:
            return compare_main(args[1:])
        except OSError as exc:  # an unreadable/unwritable path: one line naming it, like every other error
            where = f"{exc.filename}: {exc.strerror or exc}" if exc.filename is not None else str(exc)
            print(f"workbench.py compare: error: {where}", file=sys.stderr)
            return 2
    from legged_tendon.sysid.cli import main as cli_main

    return cli_main(args)


if __name__ == "__main__":
    sys.exit(main())
