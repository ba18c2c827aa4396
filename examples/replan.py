"""Replan when an obstacle appears while the robot moves (iSAM2 execution + remaining-horizon replanning).

Plans pick-and-place on Zora, executes 45 % of the slices (the object is held), then a sphere appears on the rest of
the planned path: the Replanner takes it (``add_obstacle``), replans the remaining horizon from the
executed slice on (``replan``) and executes the rest. Plots the old and new plans and the sphere.

    python examples/replan.py --demos 8 --out figures/
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from _common import hal_skill, save_figure, transport_slice


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demos", type=int, default=8, help="HAL demonstrations (default: %(default)s)")
    parser.add_argument("--appear", type=float, default=0.45, help="fraction of slices executed before (default: 0.45)")
    parser.add_argument("--out", type=Path, default=Path("example-figures"))
    args = parser.parse_args(argv)

    import matplotlib.pyplot as plt

    import dbnimit as dbn
    from dbnimit.errors import SceneError
    from dbnimit.execution import sample_contexts
    from dbnimit.inference.adapter import from_skill
    from dbnimit.inference.judge import collision_free
    from dbnimit.inference.replanning import Replanner
    from dbnimit.reproduction import plan_from_trajectory

    skill = hal_skill("pick_and_place", args.demos)
    context = sample_contexts("pick_and_place", 1, seed=7)[0]
    problem = from_skill(skill, context.scene())
    replanner = Replanner(problem)
    executed = int(args.appear * problem.L)
    for _ in range(executed):
        replanner.step()                                  # executed as planned, iSAM2 updating the rest
    before = replanner.estimate()
    old = plan_from_trajectory(problem, before, "incremental", 0.0).effector
    # the sphere: on the transport still to come, as near its middle as the arm (now at slice executed - 1)
    # allows: an obstacle may not appear inside the robot (SceneError), so try slices outward from the middle
    middle = transport_slice(skill, after=executed + 5)
    for k in sorted(range(executed + 5, problem.L), key=lambda k: abs(k - middle)):
        sphere = dbn.Sphere(center=old[k], radius=0.04)
        try:
            replanner.add_obstacle(sphere)
            break
        except SceneError:
            continue
    ahead = np.asarray(sphere.center)
    hit_before = not collision_free(replanner.problem, before)
    replanner.replan()
    Q = replanner.run()
    new = plan_from_trajectory(replanner.problem, Q, "incremental", 0.0).effector
    clear = collision_free(replanner.problem, Q)

    fig, ax = plt.subplots(figsize=(6, 4.5))
    ax.plot(old[:, 0], old[:, 2], color="0.6", ls="--", label="plan before the obstacle appeared")
    ax.plot(new[:, 0], new[:, 2], color="C3", lw=2, label="executed after replanning")
    ax.plot(*new[executed - 1, [0, 2]], "ko", label=f"slice {executed - 1}: obstacle seen")
    ax.add_patch(plt.Circle((ahead[0], ahead[2]), 0.04, color="C0", alpha=0.4, label="obstacle"))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_aspect("equal")
    ax.legend(fontsize=8, loc="best")
    ax.set_title(f"replanned in {1e3 * replanner.replans[-1].seconds:.0f} ms; collision-free {clear}", fontsize=10)
    path = save_figure(fig, args.out / "replan.png")
    print(f"old plan hits the new sphere: {hit_before}; after replanning collision-free: {clear}; "
          f"executed slices unchanged: {np.allclose(Q[:executed], before[:executed], atol=1e-12)}")
    return {"hit_before": hit_before, "collision_free": clear, "executed": executed, "before": before, "Q": Q,
            "figure": path}


if __name__ == "__main__":
    main()
