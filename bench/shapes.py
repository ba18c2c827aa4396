"""``dbnimit bench shapes``: what obstacles cost in number, 1 → 50 of every shape on one skill.

The column pick-and-place skill on Zora (``dbnimit.bench._scenes.column_scene``, T steps) is planned with ONE
sphere of the column; then 9 and 49 more obstacles (boxes, cylinders, capsules and spheres, sizes 2–6 cm) are
scattered through the arm's workspace around that plan, each drawn at random and kept only when it stays
``--gap`` m clear of every collision sphere of the one-obstacle plan (so the same plan is feasible and the
solver does comparable work, while the clutter is near the arm: inside the broad phase's reach of many spheres).
Per obstacle count, in one process: one linearisation of the whole horizon at the one-obstacle plan, the
obstacle factor's own evaluation there (rows + sparse Jacobian + curvature), ``clearance`` (the judge's
distances, with its broad phase) against every pair computed exactly (no broad phase: the cost the broad phase
saves), and the batch plan ``reproduce`` computes (cold) with its iterations, constraints met and collision
freedom. Times are CPU times of this process (``time.process_time``; the machine may be shared), the best over
``--repeats`` rounds that visit every count in turn (4 calls per round for the evaluations). Ratios are to the
one-obstacle row. With ``--shelf-contexts N``: the cluttered shelf (the task file's ``shelf`` variant of
pick_and_place) against the free scene on N contexts, CPU time of the batch plan and of one linearisation.
Results: docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

NAME = "shapes"
HELP = "Obstacle cost 1 -> 50 obstacles (boxes, cylinders, capsules) on one skill: linearisation, clearance, solve."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--steps", type=int, default=100, help="time steps T of the skill (default: %(default)s)")
    parser.add_argument("--counts", type=int, nargs="+", default=[1, 10, 50], help="obstacle counts (first: 1)")
    parser.add_argument("--repeats", type=int, default=3, help="solves per count (median; default: %(default)s)")
    parser.add_argument("--gap", type=float, default=0.06,
                        help="clearance (m) of the added obstacles from the one-obstacle plan's spheres")
    parser.add_argument("--seed", type=int, default=0, help="seed of the clutter (default: %(default)s)")
    parser.add_argument("--shelf-contexts", type=int, default=0, metavar="N",
                        help="also: the cluttered shelf against the free scene on N contexts of pick_and_place (0: skip)")
    parser.add_argument("--lm", action="store_true",
                        help="also solve every count with the plain LM (optimizer: lm) in the same rounds")
    parser.add_argument("--json", metavar="OUT", help="also write the rows to this JSON file")


def _cpu_ms(fn) -> float:
    """CPU time (ms) of one call: process time, so that other processes on a shared machine count less."""
    t0 = time.process_time()
    fn()
    return 1e3 * (time.process_time() - t0)


def random_obstacle(rng: np.random.Generator, center: np.ndarray):
    """One obstacle of a random kind (box, cylinder, capsule, sphere; 2–6 cm), randomly turned, at ``center``."""
    from scipy.spatial.transform import Rotation

    from dbnimit.scene import Box, Capsule, Cylinder, Sphere

    q = Rotation.random(random_state=int(rng.integers(1 << 31))).as_quat()
    kind = int(rng.integers(4))
    if kind == 0:
        return Box(center=center, half_extents=rng.uniform(0.01, 0.05, 3), orientation=q)
    if kind == 1:
        return Cylinder(center=center, radius=rng.uniform(0.01, 0.04), half_length=rng.uniform(0.02, 0.06), orientation=q)
    if kind == 2:
        return Capsule(center=center, radius=rng.uniform(0.01, 0.03), half_length=rng.uniform(0.02, 0.05), orientation=q)
    return Sphere(center=center, radius=rng.uniform(0.02, 0.05))


def clutter_around(centers: np.ndarray, radii: np.ndarray, count: int, gap: float, rng: np.random.Generator,
                   tries: int = 20000) -> list:
    """``count`` random obstacles in the box the spheres ``centers`` (N, S, 3) sweep (grown by 15 cm), each at
    least ``gap`` m from every sphere surface."""
    from dbnimit.geometry import distances

    flat = centers.reshape(-1, 3)
    lo, hi = flat.min(axis=0) - 0.15, flat.max(axis=0) + 0.15
    out = []
    for _ in range(tries):
        if len(out) == count:
            break
        ob = random_obstacle(rng, rng.uniform(lo, hi))
        d = distances([ob], centers)[0][..., 0] - radii
        if d.min() >= gap:
            out.append(ob)
    return out


def rows(steps: int, counts: list[int], repeats: int, gap: float, seed: int, lm: bool = False) -> list[dict[str, Any]]:
    """One row per obstacle count (the first the reference); ``lm``: also the plain LM's solve (``lm_solve_ms``)."""
    from dbnimit.bench import _scenes as scenes
    from dbnimit.inference.batch import linearize
    from dbnimit.inference.constraints import plan_batch
    from dbnimit.inference.engines import solver_for
    from dbnimit.inference.judge import collision_free, constraints_met
    from dbnimit.factors.obstacle import clearance, exact_clearance
    from dbnimit.geometry import distances
    from dbnimit.inference.adapter import from_skill
    from dbnimit.scene import Scene

    show = scenes.column_scene(steps=steps)
    skill = show.learn()
    objects = {"mug": scenes.PICK, "target": scenes.PLACE}
    one = [show.scene.obstacles[1]]
    base = from_skill(skill, Scene(objects=objects, obstacles=one, start_q=show.scene.start_q))
    Q = plan_batch(base, solver_for(base.settings)).q
    centers = base.kin.centers(Q)
    radii = base.kin.sphere_radii
    rng = np.random.default_rng(seed)
    clutter = clutter_around(centers, radii, max(counts) - 1, gap, rng)
    problems = []
    for count in counts:
        obstacles = one + clutter[:count - 1]
        problem = from_skill(skill, Scene(objects=objects, obstacles=obstacles, start_q=show.scene.start_q))
        term = next(t for t in problem.slice_terms if t.name == "obstacle")
        ctx = problem.context(Q)
        ctx.sparse = True
        problems.append((obstacles, problem, term, ctx))
    solver = solver_for(base.settings)
    plain = solver_for(base.settings.with_(optimizer="lm")) if lm else None
    keys = ("linearize", "factor", "clearance", "exact", "solve", "lm_solve")
    best = [{k: np.inf for k in keys} for _ in counts]
    plans, lm_plans = [None] * len(counts), [None] * len(counts)
    for _ in range(max(1, repeats)):  # rounds over the counts, so a busy moment of the machine hits every count
        for j, (obstacles, problem, term, ctx) in enumerate(problems):
            arrays = list(problem.obstacles)
            for _ in range(4):
                for key, fn in (("linearize", lambda: linearize(problem, Q)), ("factor", lambda: term.evaluate(ctx)),
                                ("clearance", lambda: clearance(problem, centers)),
                                ("exact", lambda: distances(arrays, centers))):
                    best[j][key] = min(best[j][key], _cpu_ms(fn))
            t0 = time.process_time()
            plans[j] = plan_batch(problem, solver)
            best[j]["solve"] = min(best[j]["solve"], 1e3 * (time.process_time() - t0))
            if plain is not None:
                t0 = time.process_time()
                lm_plans[j] = plan_batch(problem, plain)
                best[j]["lm_solve"] = min(best[j]["lm_solve"], 1e3 * (time.process_time() - t0))
    out = []
    for j, (obstacles, problem, term, ctx) in enumerate(problems):
        kinds: dict[str, int] = {}
        for o in obstacles:
            kinds[o.kind] = kinds.get(o.kind, 0) + 1
        res = plans[j]
        out.append({"obstacles": len(obstacles), "kinds": kinds,
                    "pairs_near": int(np.count_nonzero(clearance(problem, centers) < exact_clearance(problem) - 1e-9)),
                    "linearize_ms": round(best[j]["linearize"], 3), "obstacle_factor_ms": round(best[j]["factor"], 3),
                    "clearance_ms": round(best[j]["clearance"], 3), "exact_all_pairs_ms": round(best[j]["exact"], 3),
                    "solve_ms": round(best[j]["solve"], 1), "iterations": int(res.iterations),
                    "constraints_met": bool(constraints_met(problem, res.q)),
                    "collision_free": bool(collision_free(problem, res.q))})
        if lm_plans[j] is not None:
            other = lm_plans[j]
            out[-1].update({"lm_solve_ms": round(best[j]["lm_solve"], 1), "lm_iterations": int(other.iterations),
                            "lm_constraints_met": bool(constraints_met(problem, other.q)),
                            "lm_collision_free": bool(collision_free(problem, other.q))})
    ref = out[0]
    for row in out:
        for key in ("linearize_ms", "obstacle_factor_ms", "clearance_ms", "solve_ms") + (("lm_solve_ms",) if lm else ()):
            row[key.replace("_ms", "_ratio")] = round(row[key] / max(ref[key], 1e-9), 2)
    return out


def shelf_rows(n_contexts: int, repeats: int, seed: int = 0) -> list[dict[str, Any]]:
    """Per context of pick_and_place (``sample_contexts(task, N, seed + 100)``, the skill ``bench tasks`` learns): the
    CPU time of the batch plan (best of ``repeats``) and of one linearisation at its optimum (best of 5·repeats), free
    and in the task file's ``shelf`` variant."""
    from dbnimit.bench.tasks import _skill
    from dbnimit.execution import sample_contexts
    from dbnimit.execution.contexts import with_variant
    from dbnimit.inference.adapter import from_skill
    from dbnimit.inference.batch import linearize
    from dbnimit.inference.constraints import plan_batch
    from dbnimit.inference.engines import solver_for

    skill = _skill("pick_and_place", seed, False)
    out = []
    for context in sample_contexts("pick_and_place", n_contexts, seed=seed + 100):
        problems = {"free": from_skill(skill, context.scene()),
                    "shelf": from_skill(skill, with_variant(context, "shelf").scene())}
        best = {k: [np.inf, np.inf, 0] for k in problems}
        for _ in range(max(1, repeats)):
            for key, problem in problems.items():
                t0 = time.process_time()
                res = plan_batch(problem, solver_for(problem.settings))
                best[key][0] = min(best[key][0], 1e3 * (time.process_time() - t0))
                best[key][2] = int(res.iterations)
                for _ in range(5):
                    best[key][1] = min(best[key][1], _cpu_ms(lambda: linearize(problem, res.q)))
        out.append({"context": int(context.seed or 0), "obstacles": len(problems["shelf"].obstacles),
                    **{f"{k}_{name}": round(v[i], 3) for k, v in best.items()
                       for i, name in enumerate(("solve_ms", "linearize_ms", "iterations"))}})
    return out


def run(args: argparse.Namespace) -> int:
    import json

    from dbnimit.errors import ConfigError
    from dbnimit.fileio import atomic_write_bytes

    if not args.counts or args.counts[0] != 1 or any(c < 1 for c in args.counts):
        raise ConfigError(f"--counts: expected counts >= 1 starting with 1 (the reference), got {args.counts}")
    table = rows(args.steps, args.counts, args.repeats, args.gap, args.seed, args.lm)
    print(f"Column skill on Zora (T = {args.steps}), one column sphere + random boxes / cylinders / capsules / spheres "
          f"≥ {args.gap:.2f} m from the one-obstacle plan; ratios to the one-obstacle row.\n")
    print("| obstacles | pairs within the exact clearance | linearise ms (×) | obstacle factor ms (×) | clearance ms (×) | "
          "every pair exact ms | solve ms (×) | iterations | met / free |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in table:
        print(f"| {r['obstacles']} | {r['pairs_near']} | {r['linearize_ms']:.2f} ({r['linearize_ratio']:.2f}) | "
              f"{r['obstacle_factor_ms']:.2f} ({r['obstacle_factor_ratio']:.2f}) | {r['clearance_ms']:.2f} "
              f"({r['clearance_ratio']:.2f}) | {r['exact_all_pairs_ms']:.2f} | {r['solve_ms']:.0f} ({r['solve_ratio']:.2f}) | "
              f"{r['iterations']} | {r['constraints_met']} / {r['collision_free']} |")
    if args.lm:
        print("\nThe plain LM (optimizer: lm), same rounds:\n")
        print("| obstacles | solve ms (×) | iterations | met / free |")
        print("|---|---|---|---|")
        for r in table:
            print(f"| {r['obstacles']} | {r['lm_solve_ms']:.0f} ({r['lm_solve_ratio']:.2f}) | {r['lm_iterations']} | "
                  f"{r['lm_constraints_met']} / {r['lm_collision_free']} |")
    shelf = shelf_rows(args.shelf_contexts, args.repeats, args.seed) if args.shelf_contexts > 0 else []
    if shelf:
        solve = np.array([r["shelf_solve_ms"] / r["free_solve_ms"] for r in shelf])
        lin = np.array([r["shelf_linearize_ms"] / r["free_linearize_ms"] for r in shelf])
        print(f"\nCluttered shelf ({shelf[0]['obstacles']} boxes and cylinders) against the free scene, pick_and_place, "
              f"{len(shelf)} contexts (CPU ms, best of {args.repeats}):\n")
        print("| scene | solve ms median | linearise ms median | iterations median |")
        print("|---|---|---|---|")
        for key in ("free", "shelf"):
            print(f"| {key} | {np.median([r[key + '_solve_ms'] for r in shelf]):.1f} | "
                  f"{np.median([r[key + '_linearize_ms'] for r in shelf]):.2f} | "
                  f"{np.median([r[key + '_iterations'] for r in shelf]):.0f} |")
        print(f"\nshelf ÷ free: solve {np.median(solve):.2f}× median, {solve.max():.2f}× worst; "
              f"linearisation {np.median(lin):.2f}× median")
    if args.json:
        atomic_write_bytes(args.json, json.dumps({"rows": table, "shelf": shelf}, indent=1).encode())
    return 0
