"""Learn a handwritten letter from the pbdlib demonstrations and plot what was learned.

Learns the letters task (tasks/letters.yaml: constant frames at the start and end point) from all but
one demonstration of a letter, reproduces the held-out one from its start and end points by
factor-graph MAP inference, and plots the demonstrations, the reproduction and the held-out demo.

    python examples/learn_letters.py --letter G --out figures/
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from _common import save_figure


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=None, help="pbdlib data folder (default: the one `dbnimit data fetch pbdlib` filled)")
    parser.add_argument("--letter", default="G", help="letter file X.npz (default: %(default)s)")
    parser.add_argument("--demos", type=int, default=10, help="demonstrations used, the last held out (default: 10)")
    parser.add_argument("--out", type=Path, default=Path("example-figures"))
    args = parser.parse_args(argv)

    import matplotlib.pyplot as plt

    import dbnimit as dbn
    from dbnimit import tasks
    from dbnimit.bench.real import trajectory_errors, velocity_sigma_of, with_endpoint_frames
    from dbnimit.pbdlib import default_data_folder, load_letters

    folder = args.data or default_data_folder()
    if folder is None:
        parser.error("no pbdlib data found; run `dbnimit data fetch pbdlib` or pass --data")
    letters = Path(folder) / "letters" if (Path(folder) / "letters").is_dir() else Path(folder)
    demos = [with_endpoint_frames(d) for d in load_letters(letters / f"{args.letter}.npz")[:args.demos]]
    train, held = demos[:-1], demos[-1]

    task = dbn.Task.load(tasks.path("letters"))
    skill = dbn.learn(task, train)
    scene = dbn.Scene(objects={"start": held.effector.position[0], "end": held.effector.position[-1]})
    plan = dbn.reproduce(skill, scene, method="batch", settings={"velocity_sigma": velocity_sigma_of(train)})
    rmse, endpoint = trajectory_errors(plan.effector, held.effector.position)

    fig, ax = plt.subplots(figsize=(5, 5))
    for d in train:
        ax.plot(*d.effector.position.T, color="0.75", lw=1)
    ax.plot(*held.effector.position.T, "k--", lw=1.5, label=f"held-out demo {held.name}")
    ax.plot(*plan.effector.T, color="C3", lw=2, label=f"reproduction (RMSE {rmse:.2f})")
    ax.plot(*held.effector.position[[0, -1]].T, "o", color="C0", label="given start / end")
    ax.set_aspect("equal")
    ax.legend(fontsize=8, loc="best")
    ax.set_title(f"letter {args.letter}: learned from {len(train)} demonstrations")
    save_figure(fig, args.out / f"letter_{args.letter}.png")
    print(f"letter {args.letter}: RMSE {rmse:.3f}, endpoint error {endpoint:.3f} (data units)")
    return {"rmse": rmse, "endpoint": endpoint, "figure": args.out / f"letter_{args.letter}.png"}


if __name__ == "__main__":
    main()
