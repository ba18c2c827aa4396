"""Write a new factor type and use it: a floor the reproduced letter must stay above.

The factor lives in a plug-in package of its own, ``examples/plane_side`` (module
``dbnimit_plane_side/plane_side.py``: a residual, its Jacobian, a Params dataclass; docs/new_factor.md).
Its entry point in the group ``dbnimit.factors`` makes the registry find it by name once installed; the
settings then name it like any shipped type. The letter is reproduced with and without the floor, and
the plot shows both against it.

    pip install examples/plane_side
    python examples/new_factor.py --letter G --out figures/
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from _common import save_figure

HERE = Path(__file__).resolve().parent


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=None, help="pbdlib data folder (default: the one `dbnimit data fetch pbdlib` filled)")
    parser.add_argument("--letter", default="G")
    parser.add_argument("--demos", type=int, default=10)
    parser.add_argument("--out", type=Path, default=Path("example-figures"))
    args = parser.parse_args(argv)

    import matplotlib.pyplot as plt

    import dbnimit as dbn
    import dbnimit.factors as factors
    from dbnimit import tasks
    from dbnimit.bench.real import velocity_sigma_of, with_endpoint_frames
    from dbnimit.inference.settings import DEFAULT_FACTORS, InferenceSettings
    from dbnimit.pbdlib import default_data_folder, load_letters

    if "plane_side" not in factors.available():                # listed once the plug-in package is installed
        parser.error(f"the factor type plane_side is not installed; run: pip install {HERE / 'plane_side'}")

    folder = args.data or default_data_folder()
    if folder is None:
        parser.error("no pbdlib data found; run `dbnimit data fetch pbdlib` or pass --data")
    letters = Path(folder) / "letters" if (Path(folder) / "letters").is_dir() else Path(folder)
    demos = [with_endpoint_frames(d) for d in load_letters(letters / f"{args.letter}.npz")[:args.demos]]
    skill = dbn.learn(dbn.Task.load(tasks.path("letters")), demos[:-1])
    held = demos[-1]
    scene = dbn.Scene(objects={"start": held.effector.position[0], "end": held.effector.position[-1]})
    sigma_v = velocity_sigma_of(demos[:-1])
    free = dbn.reproduce(skill, scene, method="batch", settings={"velocity_sigma": sigma_v})
    # a floor the letter must stay above: 30 % up its height (below its start and end point), y >= f, i.e. the
    # plane_side factor with n = (0, -1), d = -f
    y = free.effector[:, 1]
    ends = held.effector.position[[0, -1], 1]
    floor = min(y.min() + 0.3 * (y.max() - y.min()), ends.min() - 0.05 * (y.max() - y.min()))
    settings = InferenceSettings(velocity_sigma=sigma_v, factors=DEFAULT_FACTORS + ("plane_side",),
                                 factor_params={"plane_side": {"normal": (0.0, -1.0), "offset": -floor, "sigma": 0.05}})
    walled = dbn.reproduce(skill, scene, method="batch", settings=settings)
    below_free = float(floor - free.effector[:, 1].min())
    below_walled = float(floor - walled.effector[:, 1].min())

    fig, ax = plt.subplots(figsize=(5, 5))
    ax.plot(*free.effector.T, color="0.6", ls="--", label=f"without the factor ({below_free:.2f} below the floor)")
    ax.plot(*walled.effector.T, color="C3", lw=2, label=f"with plane_side ({max(below_walled, 0):.2f} below)")
    ax.axhline(floor, color="C0", lw=3, alpha=0.5, label="floor")
    ax.set_aspect("equal")
    ax.legend(fontsize=8, loc="best")
    ax.set_title(f"letter {args.letter}: a new factor type, plane_side", fontsize=10)
    path = save_figure(fig, args.out / "new_factor.png")
    print(f"furthest below the floor: {below_free:.3f} without, {below_walled:.3f} with the factor "
          f"(residual max {walled.residuals['plane_side'].max():.2f} sigma)")
    return {"below_free": below_free, "below_walled": below_walled, "floor": floor, "figure": path}


if __name__ == "__main__":
    main()
