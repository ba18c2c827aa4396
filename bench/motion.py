"""``dbnimit bench motion``: does the arm follow the plan? Joint steps against the velocity limits, the tool's
deviation from the checked path in execution, the joint lag, and the executed duration with obstacles ÷ free.

Per task one skill is learned from the HAL demonstrator (ground truth, as ``dbnimit bench robots``), reproduced by
the batch method on every robot of ``--robots`` in ``--contexts`` random contexts (seed + 100) and in the task file's
variants whose label contains one of the comma-separated ``--variant`` (all by default), then executed in PyBullet. Every number is
computed here from the plan and the execution log, so that two versions of dbnimit compare alike:

- *largest step / limit*: max over joints and pairs of |q_{t+1} − q_t| / (v_max Δt) at the plan's own pace
  (t / time_scale); above 1 the executor has to slow that interval down;
- *tool deviation*: per run the largest distance of the executed tool from the nearest point of the straight
  joint-space segment the plan runs between the two slices the motion is between (the path the sweep check
  clears), over every logged sample of the motion (a retreat after a release, which leaves the plan, excluded);
  the table gives the median and the largest over runs;
- *joint lag*: per run the largest joint difference between the executed and the planned configuration when the
  commanded motion passed each slice; the largest over runs;
- *duration*: executed time from the first to the last slice passed; for a variant its ratio to the free run of the
  same context (median and largest over contexts).
"""

from __future__ import annotations

import argparse

import numpy as np

NAME = "motion"
HELP = "Plans against the velocity limits and how closely execution follows them: tool deviation, lag, duration."

TASK_NAMES = ("pick_and_place", "pouring", "whiteboard")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robots", default="zora,panda", help="comma-separated robot profiles (default: %(default)s)")
    parser.add_argument("--contexts", type=int, default=5, help="random contexts per task (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="seed of demonstrations and contexts (default: %(default)s)")
    parser.add_argument("--only", default="whiteboard", help="comma-separated tasks (default: %(default)s)")
    parser.add_argument("--variant", default="",
                        help="comma-separated: run the variants whose label contains one of these (default: all)")
    parser.add_argument("--json", metavar="OUT", help="also write the per-run numbers to this JSON file")


def step_ratio(plan, velocity_limits: np.ndarray) -> float:
    """Largest |q_{t+1} − q_t| / (v_max Δt) of ``plan`` at its own pace (t / time_scale)."""
    t = np.asarray(plan.t, float) / max(1.0, float(plan.time_scale or 1.0))
    dt = np.diff(t)[:, None]
    return float(np.max(np.abs(np.diff(plan.q, axis=0)) / (dt * velocity_limits), initial=0.0))


def path_deviation(chain, q: np.ndarray, ex) -> float:
    """Largest tool distance (m) of the logged execution from the plan's straight joint segments (see the module)."""
    times = np.asarray(ex.slice_times, float)
    releases = [e["time"] for e in ex.events if e["action"] == "release"]
    worst = 0.0
    passed = np.flatnonzero(np.isfinite(times))
    for a, b in zip(passed[:-1], passed[1:]):
        if b != a + 1 or any(times[a] <= r < times[b] for r in releases):
            continue                         # skipped slices, or a retreat off the plan between them
        inside = (ex.t >= times[a]) & (ex.t <= times[b])
        if not inside.any():
            continue
        X = ex.q[inside]
        d = q[b] - q[a]
        length = float(d @ d)
        frac = np.clip((X - q[a]) @ d / length, 0.0, 1.0) if length > 0 else np.zeros(len(X))
        nearest = q[a] + frac[:, None] * d
        tool = np.linalg.norm(np.asarray(chain.fk(X), float)[:, :3, 3] - np.asarray(chain.fk(nearest), float)[:, :3, 3],
                              axis=1)
        worst = max(worst, float(tool.max()))
    return worst


def slice_lag(q: np.ndarray, ex) -> float:
    """Largest joint difference (rad) between executed and planned when the commanded motion passed each slice."""
    times = np.asarray(ex.slice_times, float)
    passed = np.flatnonzero(np.isfinite(times))
    at = np.stack([np.interp(times[passed], ex.t, ex.q[:, j]) for j in range(ex.q.shape[1])], axis=1)
    return float(np.max(np.abs(at - q[passed]), initial=0.0))


def measure(skill, context, robot: str) -> dict:
    """One run: reproduce, execute, and the numbers of the table (or the refusal)."""
    from dbnimit import pipeline
    from dbnimit.errors import DbnimitError
    from dbnimit.robots import load

    chain = load(robot)
    try:
        plan = pipeline.reproduce_stage(skill, context, "batch", progress=False, robot=robot)
    except DbnimitError as exc:
        return {"refused": str(exc).split(":")[0]}
    ex, outcome = pipeline.simulate_stage(plan, context, video=False, progress=False, robot=robot)
    q = np.clip(np.asarray(plan.q, float), chain.lower, chain.upper)
    times = np.asarray(ex.slice_times, float)
    return {"success": bool(outcome.success), "step_ratio": step_ratio(plan, np.asarray(chain.velocity_limits, float)),
            "time_scale": float(plan.time_scale), "tool_deviation_m": path_deviation(chain, q, ex),
            "joint_lag_rad": slice_lag(q, ex), "duration_s": float(np.nanmax(times) - times[0]),
            "collision_free": bool(plan.success["collision_free"])}


def _row(label: str, robot: str, runs: list[dict], free: list[dict] | None) -> str:
    done = [r for r in runs if "refused" not in r]
    if not done:
        return f"| {label} | {robot} | 0/{len(runs)} (refused) | | | | | | |"
    dev = np.array([r["tool_deviation_m"] for r in done]) * 1000
    ratio = "—"
    if free is not None:
        pairs = [r["duration_s"] / f["duration_s"] for r, f in zip(runs, free) if "refused" not in r and "refused" not in f]
        if pairs:
            ratio = f"{np.median(pairs):.2f} / {np.max(pairs):.2f}"
    return (f"| {label} | {robot} | {sum(r['success'] for r in done)}/{len(runs)} | "
            f"{sum(r['step_ratio'] <= 1.0 + 1e-6 for r in done)}/{len(done)} | "
            f"{np.median([r['step_ratio'] for r in done]):.2f} / {np.max([r['step_ratio'] for r in done]):.2f} | "
            f"{np.median(dev):.1f} / {np.max(dev):.1f} | {np.max([r['joint_lag_rad'] for r in done]):.3f} | "
            f"{np.median([r['duration_s'] for r in done]):.1f} | {ratio} |")


def run(args: argparse.Namespace) -> int:
    from dbnimit.bench.tasks import _skill
    from dbnimit.errors import ConfigError
    from dbnimit.execution import sample_contexts
    from dbnimit.execution.contexts import variants
    from dbnimit.robots import profile_names

    robots = [r.strip() for r in args.robots.split(",") if r.strip()]
    wanted = [v.strip() for v in args.variant.split(",")]
    unknown = [r for r in robots if r not in profile_names()]
    if unknown:
        raise ConfigError(f"--robots: {unknown[0]!r}: expected robot profiles among {', '.join(profile_names())}")
    tasks = tuple(t for t in TASK_NAMES if t in args.only.split(","))
    if not tasks:
        raise ConfigError(f"--only: {args.only!r}: expected some of {', '.join(TASK_NAMES)}")
    lines = [f"Contexts per task: {args.contexts} (seed {args.seed + 100}), method batch, skills from ground-truth HAL "
             f"demonstrations (seed {args.seed})", "",
             "| task (variant) | robot | success | plans within the velocity limits | largest step / limit (median / "
             "worst) | tool deviation mm (median / worst) | joint lag rad (worst) | executed s (median) | "
             "÷ free (median / worst) |", "|---|---|---|---|---|---|---|---|---|"]
    print("\n".join(lines), flush=True)
    results = []
    for name in tasks:
        skill = _skill(name, args.seed, perceived=False, factors=())
        free = sample_contexts(name, args.contexts, seed=args.seed + 100)
        groups: dict[str, list] = {name: free}
        for c in free:
            for label, variant in variants(c):
                if any(v in label for v in wanted):
                    groups.setdefault(label, []).append(variant)
        for robot in robots:
            free_runs = None
            for label, contexts in groups.items():
                runs = [measure(skill, c, robot) for c in contexts]
                if label == name:
                    free_runs = runs
                lines.append(_row(label, robot, runs, None if label == name else free_runs))
                print(lines[-1], flush=True)
                results.append({"task": name, "variant": label, "robot": robot, "runs": runs})
    if args.json:
        from dbnimit.fileio import write_json

        write_json(args.json, {"benchmark": NAME, "format_version": 1, "contexts": args.contexts, "seed": args.seed,
                               "results": results})
    return 0
