"""``dbnimit bench lay_table``: a task of sub-actions in new contexts (docs/tasks.md, "Sub-actions in any order").

The sub-actions of ``tasks/lay_table.yaml`` are learned once from the demonstrator's demonstrations (their
order drawn per demonstration), then reproduced in ``--contexts`` new contexts (the pieces drawn inside the
file's ranges, seeds apart from the demonstrations') and simulated; with ``--orders cycle`` (default) the
contexts take turns: nearest piece first, then each order the learned partial order allows, as a user
would ask for it; ``--orders nearest``: nearest first in every context. A context
succeeds when the task's predicates hold (every piece at its place, the cup on the saucer, nothing
knocked over) and the gripper took the pieces in an order that keeps the demonstrator's ``before``
pairs (the saucer before the cup). Reported: the successes, the orders reproduced and how many of
them no demonstration showed as a whole, what failed, and the contacts with the other pieces in PyBullet
(:func:`dbnimit.subactions.contacts.piece_contacts`: while one piece is handled, the arm touching another, or the
carried piece touching one it is not put on).
"""

from __future__ import annotations

import argparse
import time
from collections import Counter
from pathlib import Path

import numpy as np

NAME = "lay_table"
HELP = "lay_table (sub-actions in any order): success in new contexts, the orders reproduced."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--contexts", type=int, default=20, help="new contexts (default: %(default)s)")
    parser.add_argument("--demos", type=int, default=None, help="demonstrations (default: the task file's)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the demonstrations; contexts use seed + 100")
    parser.add_argument("--task", default="lay_table", help="a task of sub-actions (default: %(default)s)")
    parser.add_argument("--orders", choices=("cycle", "nearest"), default="cycle",
                        help="the order per context: nearest first and each allowed order in turn, or nearest first "
                             "always (default: %(default)s)")
    parser.add_argument("--demo-orders", default=None, metavar="A,B,C;...",
                        help="the demonstrations take these orders in turn (';' between orders) instead of drawing "
                             "theirs: the orders left out are then reproduced without ever being demonstrated")
    parser.add_argument("--crowd", type=float, default=None, metavar="DY",
                        help="a crowded table: every context with the plate DY m (along y) from the saucer's place, "
                             "where the pieces are in each other's way (e.g. -0.06)")
    parser.add_argument("--json", type=Path, default=None, help="write the results as JSON here")


def crowded(context, dy: float):
    """``context`` with the plate ``dy`` m (along y) from the saucer's place, standing as drawn otherwise."""
    from dataclasses import replace

    from dbnimit.errors import ConfigError

    if "plate" not in context.objects or "saucer_spot" not in context.scene_names():
        raise ConfigError(f"--crowd: expected a task with a plate and a saucer_spot (lay_table), got {context.task!r}")
    spot = context.position("saucer_spot")
    p, q = context.objects["plate"]
    return replace(context, objects={**context.objects, "plate": (np.r_[spot[0], spot[1] + dy, p[2]], q)})


def run(args: argparse.Namespace) -> int:
    from dbnimit.demonstrator.keyframes import demonstrate_keyframes
    from dbnimit.errors import ConfigError
    from dbnimit.execution.contexts import sample_contexts, task_of
    from dbnimit.fileio import write_json
    from dbnimit.subactions import chain, learn_subactions
    from dbnimit.subactions.contacts import closest_approach, piece_contacts

    if not 1 <= args.contexts <= 500:
        raise ConfigError(f"--contexts: expected a number of contexts in [1, 500], got {args.contexts}")
    task = task_of(args.task)
    if task.subactions is None:
        raise ConfigError(f"--task: expected a task of sub-actions (a task file with subactions), got {task.name!r}")
    started = time.perf_counter()
    orders = None if args.demo_orders is None else [[n.strip() for n in o.split(",") if n.strip()]
                                                      for o in args.demo_orders.split(";") if o.strip()]
    learned = learn_subactions(task, [r.truth for r in demonstrate_keyframes(task, args.demos, args.seed, orders)])
    learn_seconds = time.perf_counter() - started
    rows = []
    turns = [None] + ([list(o) for o in learned.order.orders()] if args.orders == "cycle" else [])
    for k, context in enumerate(sample_contexts(task, args.contexts, seed=args.seed + 100)):
        if args.crowd is not None:
            context = crowded(context, args.crowd)
        asked = turns[k % len(turns)]
        r = chain.run(task, context=context, order=asked, video=False, learned=learned)
        contacts = [c.to_dict() for c in piece_contacts(r.execution, r.sequence.plan, learned.grasps, task)]
        gaps = closest_approach(r.execution, r.sequence.plan, learned.grasps, task)
        rows.append({"context": context.seed, "success": r.success, "asked": asked or "nearest first", "predicates_hold": bool(r.outcome.success),
                     "planned_order": list(r.sequence.order), "executed_order": r.order, "order_kept": r.order_ok,
                     "unseen_order": tuple(r.sequence.order) not in set(learned.order.seen),
                     "failed": list(r.outcome.failed), "seconds": float(sum(r.stages.values())), "contacts": contacts,
                     "least_gap_mm": {k: round(1e3 * v, 1) if np.isfinite(v) else None for k, v in gaps.items()}})
        print(f"context {context.seed}: {'SUCCESS' if r.success else 'FAILED'} order {', '.join(r.order)}"
              + ("" if r.success else f" ({'; '.join(r.outcome.failed) or 'order not allowed'})")
              + "".join(f"; {c['by']} touched {c['piece']} ({c['depth_mm']} mm) while laying {c['subaction']}"
                        for c in contacts), flush=True)
    ok = sum(r["success"] for r in rows)
    orders = Counter(", ".join(r["planned_order"]) for r in rows)
    out = {"task": task.name, "demonstrations": len(learned.order.seen),
           "demonstrated_orders": sorted({", ".join(o) for o in learned.order.seen}),
           "learned_before": [list(p) for p in learned.order.before], "orders_mode": args.orders, "crowd": args.crowd,
           "contexts": len(rows), "successes": ok, "runs_with_contacts": sum(bool(r["contacts"]) for r in rows),
           "contacts": sum(len(r["contacts"]) for r in rows),
           "least_gap_mm": {k: min((r["least_gap_mm"][k] for r in rows if r["least_gap_mm"][k] is not None),
                                   default=None) for k in ("arm", "carried")},
           "order_kept": sum(r["order_kept"] for r in rows), "unseen_orders": sum(r["unseen_order"] for r in rows),
           "orders": dict(orders), "learn_seconds": learn_seconds,
           "seconds_per_context": float(sum(r["seconds"] for r in rows) / len(rows)), "rows": rows}
    print(f"{task.name}: {ok}/{len(rows)} new contexts succeed; order kept in {out['order_kept']}/{len(rows)}; "
          f"{out['contacts']} contacts with other pieces in {out['runs_with_contacts']} runs (closest: arm "
          f"{out['least_gap_mm']['arm']} mm, carried piece {out['least_gap_mm']['carried']} mm); "
          f"orders {dict(orders)} ({out['unseen_orders']} never demonstrated as a whole); learned "
          f"{', '.join(f'{a} before {b}' for a, b in learned.order.before) or 'no precedence'} from "
          f"{out['demonstrations']} demonstrations in the orders {'; '.join(out['demonstrated_orders'])}; "
          f"learn {learn_seconds:.1f} s, {out['seconds_per_context']:.1f} s per context")
    if args.json is not None:
        write_json(args.json, out)
    return 0
