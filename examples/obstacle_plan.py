"""Reproduce pick-and-place on Zora with an obstacle on the way and plot the plan.

Learns pick-and-place from the simulated HAL demonstrator, reproduces it in a new scene once without
and once with a sphere placed on the free plan's transport path, and plots both effector paths
(top and side view) with the sphere.

    python examples/obstacle_plan.py --demos 8 --out figures/
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from _common import hal_skill, save_figure, transport_slice


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demos", type=int, default=8, help="HAL demonstrations (default: %(default)s)")
    parser.add_argument("--radius", type=float, default=0.04, help="obstacle radius, m (default: %(default)s)")
    parser.add_argument("--out", type=Path, default=Path("example-figures"))
    args = parser.parse_args(argv)

    import matplotlib.pyplot as plt

    import dbnimit as dbn
    from dbnimit.execution import sample_contexts

    skill = hal_skill("pick_and_place", args.demos)
    context = sample_contexts("pick_and_place", 1, seed=7)[0]
    free = dbn.reproduce(skill, context.scene(), method="batch")
    middle = free.effector[transport_slice(skill)]               # halfway through the transport
    sphere = dbn.Sphere(center=middle, radius=args.radius)
    scene = context.with_obstacles([sphere], "sphere").scene()
    plan = dbn.reproduce(skill, scene, method="batch")
    gap = np.linalg.norm(plan.effector - middle, axis=1).min() - args.radius

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    for ax, (i, j), name in zip(axes, [(0, 1), (0, 2)], ["top view (x, y)", "side view (x, z)"]):
        ax.plot(free.effector[:, i], free.effector[:, j], color="0.6", ls="--", label="plan without the obstacle")
        ax.plot(plan.effector[:, i], plan.effector[:, j], color="C3", lw=2, label="plan with the obstacle")
        ax.add_patch(plt.Circle((middle[i], middle[j]), args.radius, color="C0", alpha=0.4, label="obstacle"))
        for obj, marker in (("object", "s"), ("target", "^")):
            p = context.position(obj)
            ax.plot(p[i], p[j], marker, color="k", label=obj)
        ax.set_aspect("equal")
        ax.set_title(name, fontsize=10)
    axes[0].legend(fontsize=7, loc="best")
    fig.suptitle(f"pick-and-place on Zora: collision-free {plan.success['collision_free']}, "
                 f"tool-centre clearance {100 * gap:.1f} cm", fontsize=10)
    path = save_figure(fig, args.out / "obstacle_plan.png")
    print(f"free plan NLL {free.nll:.1f}; with the obstacle NLL {plan.nll:.1f}, collision-free "
          f"{plan.success['collision_free']}, constraints met {plan.success['constraints_met']}")
    return {"free": free, "plan": plan, "sphere": sphere, "figure": path}


if __name__ == "__main__":
    main()
