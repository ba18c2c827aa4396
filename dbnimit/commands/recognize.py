"""``dbnimit recognize DEMO SKILL [SKILL ...]``: which of the skills does a demonstration show?"""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "recognize"
HELP = "Rank skills by the likelihood of a demonstration: dbnimit recognize DEMO SKILL [SKILL ...]."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("demos", type=Path, help="a demonstration .npz file, or a folder of them (each recognised)")
    parser.add_argument("skills", type=Path, nargs="+", help="skill files (named by their file names)")
    parser.add_argument("--threshold", type=float, default=None,
                        help="'none of these' when the demo's deviation from its best skill (mean squared whitened "
                             "residual plus alignment cost, nats per slice and dimension) exceeds this; default: each "
                             "skill's own threshold (dbnimit learn --calibrate), none if it has none")
    parser.add_argument("--json", type=Path, default=None, help="write the rankings as JSON here")


def run(args: argparse.Namespace) -> int:
    from ..demonstration import Demonstration, load_demonstrations
    from ..errors import ConfigError
    from ..fileio import write_json
    from ..learning import Skill
    from ..recognition import recognize

    if args.threshold is not None and not abs(args.threshold) < float("inf"):
        raise ConfigError(f"--threshold: expected a finite number, got {args.threshold}")
    skills = {}
    for path in args.skills:
        if path.stem in skills:
            raise ConfigError(f"{path}: skills: two skill files are named {path.stem!r}; rename one")
        skills[path.stem] = Skill.load(path)
    demos = load_demonstrations(args.demos) if args.demos.is_dir() else [Demonstration.load(args.demos)]
    out, unknown = [], 0
    for demo in demos:
        result = recognize(demo, skills, threshold=args.threshold)
        unknown += result.none_of_these
        print(f"{demo.name}:")
        print(result.table())
        out.append({"demo": demo.name, "best": result.best, "margin": result.margin, "threshold": result.threshold,
                    "statistic": result.statistic,
                    "ranking": [{"skill": s.name, "score": s.score, "fit": s.fit, "alignment": s.alignment,
                                 "deviation": s.deviation} for s in result.ranking]})
    if args.json is not None:
        write_json(args.json, out)
    return 1 if unknown else 0
