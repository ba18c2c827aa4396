"""``dbnimit demo`` for a task of sub-actions (lay_table, docs/tasks.md "Sub-actions in any order"): the chain of
:mod:`dbnimit.subactions.chain`, its summary printed and its files written into --out."""

from __future__ import annotations

import argparse


def check_subaction_options(args: argparse.Namespace, task) -> list[str] | None:
    """The --order as a list (None without one); ConfigError for options this chain does not take."""
    from ..errors import ConfigError

    if task.subactions is None:
        raise ConfigError(f"--order: expected a task of sub-actions (a task file with subactions), got {task.name!r}")
    unsupported = [name for name, given in (("--demos-from", args.demos_from is not None),
                                            ("--synthetic", args.synthetic)) if given]
    if unsupported:
        raise ConfigError(f"{unsupported[0]}: expected the task file's demonstrator for a task of sub-actions "
                          f"({task.name})")
    if args.order is None:
        return None
    return [name.strip() for name in args.order.split(",") if name.strip()]


def run_subactions(args: argparse.Namespace, results: tuple[str, ...]) -> int:
    """Run the chain for ``args`` (dbnimit demo's options), replacing an earlier run's ``results`` in --out."""
    from ..execution.contexts import task_of
    from ..fileio import remove_results
    from . import chain

    task = task_of(args.task)
    order = check_subaction_options(args, task)
    result = chain.run(task, method=args.method, n_demos=args.demos, seed=0 if args.seed is None else args.seed,
                       order=order, video=not args.no_video, robot=args.robot)
    remove_results(args.out, results)
    files = chain.write_outputs(result, args.out)
    s = chain.summary(result)
    sub = s["subactions"]
    print(f"\ndbnimit demo: {s['task']} on {s['robot']} with {s['method']} — {'SUCCESS' if s['success'] else 'FAILED'}")
    print(f"  demonstrations: {s['demonstrations']['count']} in the orders "
          f"{'; '.join(', '.join(o) for o in s['demonstrations']['orders'])}")
    print("  learned: " + (", ".join(f"{b['first']} before {b['then']} (gap {b['gap_mean_s']:.1f} ± "
                                    f"{b['gap_std_s']:.1f} s)" for b in sub["learned_before"]) or "no precedence"))
    seen = "seen" if sub["order_seen_in_a_demonstration"] else "never demonstrated as a whole"
    print(f"  reproduced in the order {', '.join(sub['planned_order'])} ({seen}); executed "
          f"{', '.join(sub['executed_order'])}: {'allowed' if sub['order_kept'] else 'NOT allowed'}")
    if s["failed"]:
        print("  failed: " + "; ".join(s["failed"]))
    for name, seconds in s["stages"].items():
        print(f"  {name:<12} {seconds:7.2f} s")
    print(f"  wrote {len(files)} files into {args.out.resolve()} (summary.json, order.json, the sub-skills, ...)")
    return 0 if s["success"] else 1
