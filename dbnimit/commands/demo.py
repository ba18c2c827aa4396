"""``dbnimit demo``: the main job on embedded defaults.

Until the end-to-end pipeline lands, the demo runs the thesis's IK study (§6.4) on a reduced
number of targets and reports where its plots went.
"""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "demo"
HELP = "Run the main job on embedded defaults (for now: the IK study of thesis §6.4, reduced)."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("dbnimit-demo"), help="output folder (default: %(default)s)")
    parser.add_argument("--targets", type=int, default=300, help="targets per workspace class (default: %(default)s)")


def run(args: argparse.Namespace) -> int:
    from ..bench import ik

    ik.run_study(targets=args.targets, out_dir=args.out)
    print(f"dbnimit demo: IK study written to {args.out.resolve()}")
    return 0
