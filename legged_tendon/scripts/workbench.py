"""Model-validation workbench:  python legged_tendon/scripts/workbench.py {generate,compare,diagnose,refit,report,coverage} ...

    python legged_tendon/scripts/workbench.py generate --effect coulomb_viscous --joint left_knee_pitch --out log.npz
    python legged_tendon/scripts/workbench.py report --log log.npz --robot tendon_biped --out report/

See docs/workbench.md; the logic lives in legged_tendon.sysid (this file only dispatches).
"""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    from legged_tendon.sysid.cli import main as cli_main

    return cli_main(argv)


if __name__ == "__main__":
    sys.exit(main())
