"""``dbnimit reproduce SKILL --scene SCENE.yaml -o PLAN.npz``: a learned skill in a new scene → a plan file."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..inference.settings import SOLVERS

NAME = "reproduce"
HELP = "Reproduce a skill in a scene (YAML) by inference and write the plan: dbnimit reproduce SKILL --scene S -o PLAN."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("skill", type=Path, help="skill file written by dbnimit learn")
    parser.add_argument("--scene", type=Path, required=True, help="scene YAML (format: docs/tutorial.md)")
    parser.add_argument("-o", "--output", type=Path, required=True, help="plan file (.npz) to write")
    parser.add_argument("--method", default=None, choices=("batch", "incremental", "greedy", "astar", "fusion"),
                        help="inference method (default: the task file's reproduction.method)")
    parser.add_argument("--solver", default=None, choices=SOLVERS,
                        help="engine of the batch MAP (default: the task file's reproduction.solver, else numpy)")
    parser.add_argument("--gtsam-optimizer", default=None, choices=("dogleg", "lm"),
                        help="gtsam's optimiser with --solver gtsam (default: the task file's, else dogleg)")
    parser.add_argument("--robot", default=None, metavar="NAME",
                        help="reproduce on this robot (default: the skill's; the skill is in task space, docs/robots.md)")


def run(args: argparse.Namespace) -> int:
    from ..checks import check_scene
    from ..execution.plan_io import save_plan
    from ..execution.scene_io import load_scene
    from ..fileio import check_output_file
    from ..learning import Skill
    from ..reproduction import reproduce

    check_output_file(args.output, "-o")
    skill = Skill.load(args.skill)
    if args.robot is not None:
        from ..task import check_robot_name

        skill.task = skill.task.for_robot(check_robot_name(args.robot))
    context, start = load_scene(args.scene, task=skill.task)   # the skill's task file builds the scene
    check_scene(skill, context, start, args.scene)
    method = args.method or skill.task.reproduction.method
    settings = None
    if args.solver or args.gtsam_optimizer:
        from ..inference.adapter import settings_for

        base = settings_for(skill, None)
        settings = base.with_(solver=args.solver or base.solver,
                              gtsam_optimizer=args.gtsam_optimizer or base.gtsam_optimizer)
    plan = reproduce(skill, context.scene(start, robot=skill.task.robot), method=method, settings=settings)
    if skill.grasp is not None:
        plan.extras["grasp"] = skill.grasp
    plan.extras["task"] = skill.task.name   # simulate checks the scene is for the same task
    plan.extras["robot"] = skill.task.robot  # ... and runs the plan on the robot it was made for
    path = save_plan(args.output, plan)
    engine = plan.extras.get("solver", "")
    print(f"dbnimit reproduce: {skill.task.robot}, {method}{' (' + engine + ')' if engine else ''}, {len(plan.t)} slices over {plan.t[-1]:.1f} s, NLL {plan.nll:.2f}, "
          f"constraints met {plan.success['constraints_met']}, collision free {plan.success['collision_free']} "
          f"({plan.seconds:.2f} s); wrote {path}")
    print(f"  {plan.extras['verdict']}")
    return 0
