"""Regenerate a robot's MJCF and USD from its ``robot.toml``.

    python -m legged_tendon.assets.generate [--robot tendon_biped] [--check]

Writes ``<name>.xml`` (MJCF, ``mjcf_writer``) and ``<name>.usda`` (UsdPhysics, ``usd_writer``).
``--check`` writes nothing and exits 1 if either committed file differs from what the parameters
generate.
"""

from __future__ import annotations

import sys
from pathlib import Path

from legged_tendon.assets.mjcf_writer import mjcf_string
from legged_tendon.assets.robot_params import RobotParams, load_robot_params, robot_dir
from legged_tendon.assets.usd_writer import usd_string
from legged_tendon.utils.parser import OneLineParser


def generated_files(params: RobotParams, folder: Path) -> dict[Path, str]:
    """Target path -> generated text, for every asset format."""
    return {folder / f"{params.name}.xml": mjcf_string(params), folder / f"{params.name}.usda": usd_string(params)}


def main(argv: list[str] | None = None) -> int:
    ap = OneLineParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="tendon_biped", help="robot folder under resources/robots")
    ap.add_argument("--check", action="store_true", help="only check the committed MJCF and USD are up to date")
    args = ap.parse_args(argv)
    folder = robot_dir(args.robot)
    params = load_robot_params(folder / "robot.toml")
    files = generated_files(params, folder)
    if args.check:
        stale = 0
        for target, text in files.items():
            ok = target.exists() and target.read_text() == text
            stale += not ok
            print(f"{target}: {'up to date' if ok else 'OUT OF DATE: run python -m legged_tendon.assets.generate'}")
        return 1 if stale else 0
    for target, text in files.items():
        tmp = target.with_name(target.name + ".tmp")
        tmp.write_text(text)
        tmp.replace(target)
        print(f"wrote {target} (total mass {params.total_mass:.2f} kg)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
