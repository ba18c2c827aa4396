"""``dbnimit bench recognize --tasks``: recognition among robot tasks from rendered and perceived demonstrations.

Per task (a shipped name or a task file): its demonstrator's runs (seed ``seed``, the task file's number of
demonstrations) are rendered and perceived (ArUco), retargeted to the robot's tool and learned as one skill, its
"none of these" threshold from their leave-one-out deviations. New runs (seed ``seed + 1``: contexts and motions
not among the training ones) are rendered and perceived the same way and recognised among all the skills; beside
it, on the same perceived effector paths, DTW 1-NN over every training demo and one HMM per task. "true none":
each task removed from the set, its new demos against the others (no skill applicable counts as "none of these").
A task demonstrated by keyframes (the tutorial's) has no HAL motion to render: its runs' ground truth stands in.
"""

from __future__ import annotations

import numpy as np

from ..errors import DataError
from ..learning import learn
from ..recognition import recognize, threshold_of
from ..recognition.baselines import HiddenMarkovModel, NearestNeighbour
from ..recognition.recognize import held_out_scores

__all__ = ["perceived_demos", "task_folds"]


def perceived_demos(task_name: str, n: int, seed: int) -> tuple:
    """The task, ``n`` demonstrations of its demonstrator (``seed``), rendered, perceived and retargeted, and whether
    they were perceived: a keyframe demonstrator has no HAL motion to render, its runs' ground truth is used."""
    from .. import pipeline
    from ..demonstrator.tasks import demonstrator_of

    task, spec = demonstrator_of(task_name)
    runs = pipeline.demonstrate_stage(task, n, seed, progress=False)
    if spec.script is None:
        return task, pipeline.prepare_stage(task, [r.truth for r in runs]), False
    pipeline.render_stage(runs, progress=False)
    demos, _ = pipeline.perceive_stage(runs, progress=False)
    return task, pipeline.prepare_stage(task, demos), True


def _verdict(demo, skills: dict, thresholds: dict) -> tuple[str | None, str | None, int]:
    """(top-ranked skill, recognised skill or None for "none of these", number of applicable skills)."""
    try:
        result = recognize(demo, skills, threshold=thresholds)
    except DataError:                        # no skill applies to the demo at all
        return None, None, 0
    return result.ranking[0].name, result.best, len(result.ranking)


def task_folds(names: list[str], seed: int, new: int, alpha: float, progress: bool = False,
               demos: int | None = None) -> dict:
    """The study of the module docstring (``demos``: training demonstrations per task, default the task file's);
    the summary dict."""
    skills, thresholds, train, tests, positions, perceived = {}, {}, {}, {}, {}, {}
    count, seen = demos, {}
    for name in names:
        task, demos, seen[name] = _training(name, seed, count)
        label = task.name
        skills[label] = learn(task, demos)
        thresholds[label] = threshold_of([s.deviation for s in held_out_scores(lambda ds: learn(task, ds), demos)], alpha)
        train[label] = demos
        tests[label] = perceived_demos(name, new, seed + 1)[1]
        perceived[label] = seen[name]
        positions[label] = [d.effector.position for d in demos]
        if progress:
            what = "perceived" if seen[name] else "ground-truth (keyframes)"
            print(f"  {label}: {len(demos)} {what} demos learned, {new} new ones", flush=True)
    labels = list(skills)
    index = {c: i for i, c in enumerate(labels)}
    confusion = np.zeros((len(labels), len(labels) + 1), dtype=int)     # last column: "none of these"
    dtw_confusion = np.zeros((len(labels), len(labels)), dtype=int)
    hmm_confusion = np.zeros_like(dtw_confusion)
    nn = NearestNeighbour([d for c in labels for d in train[c]], [c for c in labels for _ in train[c]])
    hmms = {c: HiddenMarkovModel.fit(positions[c]) for c in labels}
    top1 = applicable = 0
    true_none = {}
    for c in labels:
        for demo in tests[c]:
            top, best, count = _verdict(demo, skills, thresholds)
            top1 += top == c
            applicable += count
            confusion[index[c], index[best] if best is not None else len(labels)] += 1
            dtw_confusion[index[c], index[nn.classify(demo)]] += 1
            ll = {k: m.log_likelihood(demo.effector.position) for k, m in hmms.items()}
            hmm_confusion[index[c], index[max(ll, key=ll.get)]] += 1
        rest = {k: v for k, v in skills.items() if k != c}
        limits = {k: v for k, v in thresholds.items() if k != c}
        true_none[c] = float(np.mean([_verdict(d, rest, limits)[1] is None for d in tests[c]]))
    n = int(confusion.sum())
    return {
        "tasks": labels, "perceived": perceived, "seed": seed, "new_demos_per_task": new, "training_demos": {c: len(train[c]) for c in labels},
        "folds": n,
        "accuracy": float(top1 / n),
        "recognised": float(np.trace(confusion[:, :len(labels)]) / n),
        "dtw_accuracy": float(np.trace(dtw_confusion) / n),
        "hmm_accuracy": float(np.trace(hmm_confusion) / n),
        "false_none": float(confusion[:, -1].sum() / n),
        "true_none": float(np.mean(list(true_none.values()))),
        "true_none_per_task": true_none,
        "mean_applicable_skills": float(applicable / n),
        "confusion": confusion.tolist(), "dtw_confusion": dtw_confusion.tolist(), "hmm_confusion": hmm_confusion.tolist(),
    }


def _training(name: str, seed: int, count: int | None) -> tuple:
    """The task and ``count`` training demonstrations (None: the task file's demonstrator count), perceived."""
    from ..demonstrator.tasks import demos_of

    return perceived_demos(name, demos_of(name) if count is None else count, seed)
