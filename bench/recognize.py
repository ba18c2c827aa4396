"""``dbnimit bench recognize``: leave-one-out recognition of handwritten letters, beside DTW-1NN and an HMM.

A folder of letter-format files (``X.npz`` holding ``t`` (T,) and ``pos`` (N, T, 2); one class per file,
default the pbdlib letters A–M, found as ``bench real`` finds them). Per class, its first ``--demos``
demonstrations (default 10, the letters protocol of ``bench real``) each in turn are held out; the held-out
demo is scored against every class's skill (``tasks/letters.yaml``: relations to its own start and end
points), its own class's skill learned without it (:func:`dbnimit.recognition.recognize`). Reported:

- ``accuracy``: top-1 over all held-out demos; the confusion matrix (row: true class, column: recognised);
- ``false_none``: fraction of held-out demos of known skills called "none of these" (thresholds: each
  skill's own leave-one-out deviations, :func:`dbnimit.recognition.threshold_of` at ``--alpha``; the held-out
  demo's own class's threshold from its other demos only);
- ``true_none``: each class removed from the set in turn, the fraction of its demos called "none of these"
  by the remaining skills;
- the same folds for ``dtw_accuracy`` (DTW 1-nearest neighbour over the training demos of every class) and
  ``hmm_accuracy`` (one left-right HMM per class, Baum–Welch, highest likelihood), both on effector positions.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..fileio import write_json
from ..learning import learn
from ..recognition import ALPHA, recognize, score, threshold_of
from ..recognition.baselines import HiddenMarkovModel, NearestNeighbour

NAME = "recognize"
HELP = "Leave-one-out recognition of letters (skill likelihood vs DTW-1NN and HMM baselines)."


def load_classes(folder: Path, demos: int | None, which: str = "first") -> dict:
    """Class name (file stem) -> its first (``which="last"``: last) ``demos`` demonstrations (all if None), with
    start/end frames."""
    from ..pbdlib import load_letters
    from .real import with_endpoint_frames

    letters_dir = folder / "letters" if (folder / "letters").is_dir() else folder
    files = sorted(letters_dir.glob("*.npz"))
    if len(files) < 2:
        raise ConfigError(f"--data: expected at least two letter files X.npz in {letters_dir}, found {len(files)}")
    def chosen(all_demos: list) -> list:
        if demos is None:
            return all_demos
        return all_demos[:demos] if which == "first" else all_demos[-demos:]

    groups = {f.stem: chosen([with_endpoint_frames(d) for d in load_letters(f)]) for f in files}
    small = [k for k, v in groups.items() if len(v) < 4]
    if small:
        raise ConfigError(f"--demos: expected at least 4 demonstrations per class, {', '.join(small)} has fewer")
    return groups


class _Skills:
    """The skill of a class learned without some of its demos, each learned once: the nested folds share them (the
    skill without demos i and j serves the threshold of fold i and of fold j)."""

    def __init__(self, task, groups: dict) -> None:
        self.task, self.groups, self.cache = task, groups, {}

    def without(self, c: str, omit: frozenset):
        key = (c, omit)
        if key not in self.cache:
            self.cache[key] = learn(self.task, [d for k, d in enumerate(self.groups[c]) if k not in omit])
        return self.cache[key]

    def calibrated(self, c: str, omit: frozenset, alpha: float) -> tuple:
        """The skill of class ``c`` without the demos ``omit`` and its threshold from the leave-one-out deviations of
        the demos it was learned from."""
        keep = [k for k in range(len(self.groups[c])) if k not in omit]
        deviations = [score(self.groups[c][k], self.without(c, omit | {k})).deviation for k in keep]
        return self.without(c, omit), threshold_of(deviations, alpha)


def run_folds(groups: dict, task, progress: bool = False, alpha: float = ALPHA) -> dict:
    """Every fold of every class for the three recognisers; the summary dict (see the module docstring)."""
    classes = list(groups)
    learned = _Skills(task, groups)
    full = {c: learned.calibrated(c, frozenset(), alpha) for c in groups}
    hmms = {c: HiddenMarkovModel.fit([d.effector.position for d in demos]) for c, demos in groups.items()}
    index = {c: i for i, c in enumerate(classes)}
    confusion = np.zeros((len(classes), len(classes)), dtype=int)
    dtw_confusion = np.zeros_like(confusion)
    hmm_confusion = np.zeros_like(confusion)
    false_none = margins = 0
    margin_list, true_none = [], {}
    for c, demos in groups.items():
        for i, held in enumerate(demos):
            train = demos[:i] + demos[i + 1:]
            skills = {k: v[0] for k, v in full.items()}
            thresholds = {k: v[1] for k, v in full.items()}
            skills[c], thresholds[c] = learned.calibrated(c, frozenset({i}), alpha)
            result = recognize(held, skills, threshold=thresholds)
            top = result.ranking[0].name
            confusion[index[c], index[top]] += 1
            false_none += result.none_of_these
            margin_list.append(result.margin if top == c else -result.margin)
            others = [(d, k) for k, ds in groups.items() if k != c for d in ds] + [(d, c) for d in train]
            nn = NearestNeighbour([d for d, _ in others], [k for _, k in others])
            dtw_confusion[index[c], index[nn.classify(held)]] += 1
            models = dict(hmms)
            models[c] = HiddenMarkovModel.fit([d.effector.position for d in train])
            ll = {k: m.log_likelihood(held.effector.position) for k, m in models.items()}
            hmm_confusion[index[c], index[max(ll, key=ll.get)]] += 1
        rest = {k: v[0] for k, v in full.items() if k != c}
        limits = {k: v[1] for k, v in full.items() if k != c}
        true_none[c] = float(np.mean([recognize(d, rest, threshold=limits).none_of_these for d in demos]))
        if progress:
            print(f"  {c}: {confusion[index[c], index[c]]}/{len(demos)} recognised, "
                  f"true none {true_none[c]:.2f}", flush=True)
    n = int(confusion.sum())
    return {
        "classes": classes,
        "folds": n,
        "accuracy": float(np.trace(confusion) / n),
        "dtw_accuracy": float(np.trace(dtw_confusion) / n),
        "hmm_accuracy": float(np.trace(hmm_confusion) / n),
        "false_none": float(false_none / n),
        "true_none": float(np.mean(list(true_none.values()))),
        "true_none_per_class": true_none,
        "median_margin": float(np.median(margin_list)),
        "confusion": confusion.tolist(),
        "dtw_confusion": dtw_confusion.tolist(),
        "hmm_confusion": hmm_confusion.tolist(),
    }


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", type=Path, default=None,
                        help="folder of letter files X.npz, or a pbdlib data folder holding letters/ (default: the "
                             "shared pbdlib folder, as bench real finds it)")
    parser.add_argument("--demos", type=int, default=10,
                        help="the first N demonstrations of each class (default: %(default)s, the letters protocol)")
    parser.add_argument("--letter-demos", choices=("first", "last"), default="first",
                        help="each class's first N demos (default) or its last N (other folds, as bench real's option)")
    parser.add_argument("--alpha", type=float, default=ALPHA,
                        help="the fraction of genuine demos the 'none of these' test may reject (default: %(default)s, "
                             "dbnimit.recognition.ALPHA)")
    parser.add_argument("--tasks", default=None,
                        help="instead of letters: comma-separated robot tasks (shipped names or task files), learned "
                             "from rendered + perceived demonstrator runs and recognised on new perceived runs, e.g. "
                             "pick_and_place,pouring,whiteboard,stack_cup.yaml (bench/_recognize_tasks.py)")
    parser.add_argument("--new", type=int, default=5, help="with --tasks: new demos per task (default: %(default)s)")
    parser.add_argument("--task-demos", type=int, default=None,
                        help="with --tasks: training demos per task (default: the task file's demonstrator.demos)")
    parser.add_argument("--seed", type=int, default=0,
                        help="with --tasks: seed of the training runs (new runs: seed + 1; default: %(default)s)")
    parser.add_argument("--json", type=Path, default=None, help="write the results as JSON here")


def _print_confusion(name: str, classes: list, matrix: list, columns: list | None = None) -> None:
    print(f"{name} (row: true, column: recognised)")
    print("    " + " ".join(f"{c:>3}" for c in (columns or classes)))
    for c, row in zip(classes, matrix):
        print(f"{c:>3} " + " ".join(f"{v:3d}" if v else "  ." for v in row))


def _print_accuracies(out: dict) -> None:
    print(f"{'recogniser':<22} {'top-1':>6}")
    for key, label in (("accuracy", "skill likelihood"), ("dtw_accuracy", "DTW 1-NN"), ("hmm_accuracy", "HMM likelihood")):
        print(f"{label:<22} {out[key]:6.3f}")


def run(args: argparse.Namespace) -> int:
    from ..pbdlib import default_data_folder
    from .real import shipped_task

    if not 0.0 < args.alpha < 0.5:
        raise ConfigError(f"--alpha: expected a fraction in (0, 0.5), got {args.alpha}")
    if args.tasks is not None:
        return _run_tasks(args)

    folder = args.data if args.data is not None else default_data_folder()
    if folder is None or not Path(folder).is_dir():
        raise ConfigError(f"--data: expected a folder of letter files (or the pbdlib data folder), got {folder}")
    if args.demos < 4:
        raise ConfigError(f"--demos: expected at least 4, got {args.demos}")
    groups = load_classes(Path(folder), args.demos, args.letter_demos)
    task = shipped_task("letters")
    started = time.perf_counter()
    out = run_folds(groups, task, progress=True, alpha=args.alpha)
    out["alpha"] = args.alpha
    out["seconds"] = time.perf_counter() - started
    out["demos_per_class"] = args.demos
    out["letter_demos"] = args.letter_demos
    _print_confusion("skill likelihood", out["classes"], out["confusion"])
    _print_accuracies(out)
    print(f"none of these: false {out['false_none']:.3f} (known skill rejected), true {out['true_none']:.3f} "
          f"(class removed from the set); median margin {out['median_margin']:.3f}; {out['folds']} folds, "
          f"{out['seconds']:.1f} s")
    if args.json is not None:
        write_json(args.json, out)
    return 0


def _run_tasks(args: argparse.Namespace) -> int:
    from ._recognize_tasks import task_folds

    names = [n.strip() for n in args.tasks.split(",") if n.strip()]
    if len(names) < 2:
        raise ConfigError(f"--tasks: expected at least two tasks, got {args.tasks!r}")
    if args.new < 1 or (args.task_demos is not None and args.task_demos < 3):
        raise ConfigError(f"--new: expected at least 1, --task-demos at least 3; got {args.new}, {args.task_demos}")
    started = time.perf_counter()
    out = task_folds(names, args.seed, args.new, args.alpha, progress=True, demos=args.task_demos)
    out["alpha"] = args.alpha
    out["seconds"] = time.perf_counter() - started
    _print_confusion("skill likelihood, accepted", out["tasks"], out["confusion"], out["tasks"] + ["none of these"])
    _print_accuracies(out)
    print(f"recognised (top-1 and accepted) {out['recognised']:.3f}; none of these: false {out['false_none']:.3f}, "
          f"true {out['true_none']:.3f}; applicable skills per demo {out['mean_applicable_skills']:.2f}; "
          f"{out['folds']} new demos, {out['seconds']:.1f} s")
    if args.json is not None:
        write_json(args.json, out)
    return 0
