"""``dbnimit learn TASK DEMOS_FOLDER -o SKILL``: learn a skill from a folder of demonstrations."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "learn"
HELP = "Learn a skill from demonstrations: dbnimit learn TASK DEMOS_FOLDER -o SKILL."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("task", help="task YAML file, or the name of a shipped task (e.g. reach_target)")
    parser.add_argument("demos", type=Path, help="folder of demonstration .npz files")
    parser.add_argument("-o", "--output", type=Path, required=True, help="skill file to write")
    parser.add_argument("--robot", default=None, metavar="NAME",
                        help="the robot the skill is for (default: the task file's robot; docs/robots.md)")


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

        demos = [retarget(d, task.name) for d in demos]
    graspable = [n for n, b in task.bodies.items() if b.graspable]
    if graspable and all(d.grasp is None for d in demos):
        print(f"dbnimit learn: warning: {args.demos}: no demonstration has a grasp signal, but the task file declares "
              f"{', '.join(graspable)} graspable: the skill will never close the gripper (dbnimit record infers the "
              f"grasp from the carried object's motion)", file=sys.stderr)
    skill = learn(task, demos)
    path = skill.save(args.output)
    print(f"dbnimit learn: {task.name} for {task.robot}: {len(demos)} demonstrations -> {len(skill.relations)} relations"
          f"{', joint constraints' if skill.joints is not None else ''}"
          f"{', grasp' if skill.grasp is not None else ''}; {skill.steps} steps over {skill.duration:.2f} s; "
          f"wrote {path}")
    return 0
