"""Which skill does a demonstration show? Rank skills by likelihood; "none of these" below a learned threshold.

The threshold of a skill comes from its own held-out demonstrations (:func:`held_out_scores`: leave one
demonstration out, learn from the rest, score the one left out), so it says how low a genuine
demonstration of that skill can score; :func:`threshold_of` puts it below those scores by a margin
proportional to their spread. A demonstration whose best skill scores below that skill's threshold is
"none of these".
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from ..demonstration import Demonstration
from ..errors import DataError
from ..learning.skill import Skill
from .likelihood import BAND, WARP_SIGMA, SkillScore, score

__all__ = ["Recognition", "recognize", "held_out_scores", "threshold_of", "calibrate", "THRESHOLD_SPREAD"]

THRESHOLD_SPREAD = 3.0
"""The threshold lies this many robust standard deviations (1.4826 × the median absolute deviation) of the
held-out scores below their median."""


@dataclass(frozen=True)
class Recognition:
    """The skills ranked by score (best first), the best one's name (None: "none of these"), its margin over
    the second (nats per slice and dimension) and the threshold it was held to (None: no threshold known)."""

    ranking: list[SkillScore]
    best: str | None
    margin: float
    threshold: float | None
    inapplicable: dict[str, str] = field(default_factory=dict)
    """Skills the demonstration cannot be scored under (name -> why: another dimension, an object it lacks, no
    joint angles), left out of the ranking."""

    @property
    def none_of_these(self) -> bool:
        """True when the best skill scored below its threshold."""
        return self.best is None

    def table(self) -> str:
        """The ranking as a text table (name, score, fit, alignment cost)."""
        lines = [f"{'skill':<20} {'score':>9} {'fit':>9} {'align':>7}"]
        for s in self.ranking:
            lines.append(f"{s.name:<20} {s.score:9.3f} {s.fit:9.3f} {s.alignment:7.3f}")
        verdict = "none of these" if self.best is None else self.best
        limit = "" if self.threshold is None else f", threshold {self.threshold:.3f}"
        for name, why in self.inapplicable.items():
            lines.append(f"{name:<20} {'-':>9} (not applicable: {why})")
        lines.append(f"-> {verdict} (margin {self.margin:.3f}{limit})")
        return "\n".join(lines)


def _named(skills: Mapping[str, Skill] | Sequence[Skill]) -> list[tuple[str, Skill]]:
    if isinstance(skills, Mapping):
        items = [(str(k), v) for k, v in skills.items()]
    else:
        items = []
        for i, s in enumerate(skills):
            name = s.task.name
            items.append((name if sum(x.task.name == name for x in skills) == 1 else f"{name}#{i}", s))
    if not items:
        raise DataError("skills: expected at least one skill, got none")
    for name, s in items:
        if not isinstance(s, Skill):
            raise DataError(f"skills: {name}: expected a dbnimit.Skill, got {type(s).__name__}")
    return items


def recognize(demo: Demonstration, skills: Mapping[str, Skill] | Sequence[Skill], *,
              threshold: float | Mapping[str, float] | None = None, warp_sigma: float = WARP_SIGMA,
              band: float | None = BAND) -> Recognition:
    """Rank ``skills`` (a name → skill mapping, or a list named by their tasks) by the score of ``demo``.

    ``threshold``: one number for every skill, or one per name; default each skill's own calibrated
    threshold (``skill.recognition["threshold"]``, see :func:`calibrate`), none if it has none.
    """
    if not isinstance(demo, Demonstration):
        raise DataError(f"demo: expected a dbnimit.Demonstration, got {type(demo).__name__}")
    items = _named(skills)
    scores, inapplicable = [], {}
    for name, s in items:
        why = _inapplicable(demo, s)
        if why is None:
            scores.append(score(demo, s, name, warp_sigma=warp_sigma, band=band))
        else:
            inapplicable[name] = why
    if not scores:
        raise DataError(f"{demo.name}: no skill applies to this demonstration "
                        f"({'; '.join(f'{k}: {v}' for k, v in inapplicable.items())})")
    ranking = sorted(scores, key=lambda r: -r.score)
    best = ranking[0]
    margin = best.score - ranking[1].score if len(ranking) > 1 else float("inf")
    limit: float | None
    if isinstance(threshold, Mapping):
        limit = threshold.get(best.name)
    elif threshold is not None:
        limit = float(threshold)
    else:
        skill = dict(items)[best.name]
        limit = (skill.recognition or {}).get("threshold")
    accepted = limit is None or best.score >= limit
    return Recognition(ranking=ranking, best=best.name if accepted else None, margin=float(margin),
                       threshold=None if limit is None else float(limit), inapplicable=inapplicable)


def _inapplicable(demo: Demonstration, skill: Skill) -> str | None:
    """Why ``demo`` cannot be scored under ``skill`` (its dimension, an object of the skill's relations, joint
    angles the skill constrains), or None."""
    if demo.dim != skill.dim:
        return f"dimension {demo.dim}, the skill's is {skill.dim}"
    missing = sorted({r.object for r in skill.relations if r.object != "effector" and r.object not in demo.objects})
    if missing:
        return f"no object {', '.join(missing)}"
    if skill.joints is not None and (demo.joints is None or demo.joints.shape[1] != skill.joints.mean.shape[1]):
        return f"expected {skill.joints.mean.shape[1]} joint angles per sample"
    return None


def held_out_scores(learn_skill, demos: Sequence[Demonstration], **kwargs) -> np.ndarray:
    """Leave-one-out scores: each demo scored under the skill ``learn_skill(others)`` learned without it."""
    demos = list(demos)
    if len(demos) < 3:
        raise DataError(f"held-out scores: expected at least 3 demonstrations, got {len(demos)}")
    return np.array([score(d, learn_skill(demos[:i] + demos[i + 1:]), **kwargs).score for i, d in enumerate(demos)])


def threshold_of(scores: Sequence[float], spread: float = THRESHOLD_SPREAD) -> float:
    """The "none of these" threshold of held-out ``scores``: median − ``spread`` · 1.4826 · MAD (robust to
    one badly fitting demonstration), and never above the lowest held-out score minus one MAD."""
    s = np.asarray(scores, dtype=float)
    if s.size < 2 or not np.all(np.isfinite(s)):
        raise DataError(f"threshold: expected at least 2 finite held-out scores, got {s.tolist()}")
    med = float(np.median(s))
    mad = max(float(np.median(np.abs(s - med))), 1e-6)
    return min(med - spread * 1.4826 * mad, float(s.min()) - mad)


def calibrate(skill: Skill, task, demos: Sequence[Demonstration], **kwargs) -> Skill:
    """``skill`` with its "none of these" threshold learned from ``demos`` (the ones it was learned from): their
    leave-one-out scores under ``learn(task, others)`` give :func:`threshold_of`; stored in ``skill.recognition``."""
    from ..learning import learn

    scores = held_out_scores(lambda ds: learn(task, ds), demos, **kwargs)
    skill.recognition = {"threshold": threshold_of(scores), "held_out_scores": [float(x) for x in scores]}
    return skill
