"""``dbnimit learn TASK DEMOS_FOLDER -o SKILL``: learn a skill from a folder of demonstrations.

``dbnimit learn --update SKILL DEMO [-o OUT]`` adds one demonstration to a learned skill from the skill's sufficient
statistics (``Skill.update``; the skill file is rewritten in place unless ``-o`` says otherwise).
"""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "learn"
HELP = "Learn a skill from demonstrations: dbnimit learn TASK DEMOS_FOLDER -o SKILL (or --update SKILL DEMO)."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("task", nargs="?", help="task YAML file, or the name of a shipped task (e.g. reach_target)")
    parser.add_argument("demos", type=Path, nargs="?", help="folder of demonstration .npz files")
    parser.add_argument("-o", "--output", type=Path, default=None, help="skill file to write (with --update: default "
                                                                          "the updated skill file itself)")
    parser.add_argument("--update", type=Path, nargs=2, metavar=("SKILL", "DEMO"), default=None,
                        help="add the demonstration file DEMO to the skill file SKILL from its statistics, without "
                             "the old demonstrations")
    parser.add_argument("--calibrate", action="store_true",
                        help="also learn the skill's 'none of these' threshold for dbnimit recognize from its "
                             "demonstrations' leave-one-out scores (one extra learn per demonstration)")
    parser.add_argument("--robot", default=None, metavar="NAME",
                        help="the robot the skill is for (default: the task file's robot; docs/robots.md)")
    parser.set_defaults(_learn_parser=parser)


def resolve_task_path(task: str) -> Path:
    """A task file path: as given if it exists, else the shipped task of that name."""
    path = Path(task)
    if path.is_file() or path.suffix in (".yaml", ".yml"):
        return path
    from .. import tasks

    return tasks.path(task)


def run(args: argparse.Namespace) -> int:
    import sys

    from ..checks import check_demonstrations, stale_demonstrations
    from ..demonstration import load_demonstrations
    from ..fileio import check_output_file
    from ..learning import learn
    from ..task import Task, check_robot_name

    if args.update is not None:
        if args.task is not None or args.demos is not None or args.calibrate:
            _usage(args, "--update: expected only SKILL DEMO (and -o), not a task, a demonstrations folder or --calibrate")
        return _update(*args.update, args.output)
    if args.task is None or args.demos is None or args.output is None:
        _usage(args, "the following arguments are required: task, demos, -o/--output (or --update SKILL DEMO)")
    check_output_file(args.output, "-o")
    task = Task.load(resolve_task_path(args.task))
    if args.robot is not None:          # the same task file on another robot (its start seed per robot)
        task = task.for_robot(check_robot_name(args.robot))
    demos = load_demonstrations(args.demos)
    check_demonstrations(task, demos, sorted(args.demos.glob("*.npz")))
    stale = stale_demonstrations(args.demos)
    if stale:
        names = ", ".join(p.name for p in stale[:4]) + (", ..." if len(stale) > 4 else "")
        print(f"dbnimit learn: warning: {args.demos}: {len(stale)} of {len(demos)} demonstrations were not written "
              f"with the others ({names}; left from an earlier run?); learning from all {len(demos)}", file=sys.stderr)
    if task.robot != "hal":   # only the HAL demonstrator's demonstrations are re-expressed (retarget.from_demonstrator)
        from ..execution.retarget import retarget  # the demonstrator's hand -> the robot's tool (docs/tutorial.md)

        demos = [retarget(d, task) for d in demos]
    graspable = [n for n, b in task.bodies.items() if b.graspable]
    if graspable and all(d.grasp is None for d in demos):
        print(f"dbnimit learn: warning: {args.demos}: no demonstration has a grasp signal, but the task file declares "
              f"{', '.join(graspable)} graspable: the skill will never close the gripper (dbnimit record infers the "
              f"grasp from the carried object's motion)", file=sys.stderr)
    skill = learn(task, demos)
    if args.calibrate:
        from ..recognition import calibrate

        calibrate(skill, task, demos)
        print(f"dbnimit learn: recognition: deviation at most {skill.recognition['threshold']:.3f} (held-out "
              f"deviations {min(skill.recognition['held_out_scores']):.3f} to "
              f"{max(skill.recognition['held_out_scores']):.3f})")
    path = skill.save(args.output)
    print(f"dbnimit learn: {task.name} for {task.robot}: {len(demos)} demonstrations -> {len(skill.relations)} relations"
          f"{', joint constraints' if skill.joints is not None else ''}"
          f"{', grasp' if skill.grasp is not None else ''}; {skill.steps} steps over {skill.duration:.2f} s; "
          f"wrote {path}")
    return 0


def _usage(args: argparse.Namespace, message: str) -> None:
    """A usage error: argparse's one line and exit code 2 (a ConfigError when run without the parser)."""
    parser = getattr(args, "_learn_parser", None)
    if parser is not None:
        parser.error(message)
    from ..errors import ConfigError

    raise ConfigError(message)


def _update(skill_path: Path, demo_path: Path, output: Path | None) -> int:
    """``--update SKILL DEMO``: the skill with one more demonstration, written to ``output`` (default: in place)."""
    from ..demonstration import Demonstration
    from ..fileio import check_output_file
    from ..learning import Skill

    output = skill_path if output is None else output
    check_output_file(output, "-o")
    skill = Skill.load(skill_path)
    demo = Demonstration.load(demo_path)
    if skill.task.robot != "hal":
        from ..execution.retarget import retarget

        demo = retarget(demo, skill.task)
    updated = skill.update(demo)
    path = updated.save(output)
    print(f"dbnimit learn: {skill_path}: {len(skill.demo_names)} + 1 demonstrations ({demo.name}) -> "
          f"{len(updated.demo_names)}; {updated.steps} steps over {updated.duration:.2f} s; wrote {path}")
    return 0
