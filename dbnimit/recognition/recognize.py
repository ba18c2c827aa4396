"""Which skill does a demonstration show? Rank skills by likelihood; "none of these" past a learned threshold.

The ranking is by score (the mean log-likelihood per slice and dimension). Whether the demonstration is one of
the best skill's own is a separate question: is the demonstration as typical of the skill as the skill's genuine
demonstrations are? The statistic is its **deviation** (:attr:`SkillScore.deviation`: the mean ½ r²/σ² plus the
alignment cost — the score without the skill's entropy term ½ log 2πσ², which says how broad the skill is, not how
far the demonstration strays from it). The threshold of a skill comes from its own held-out demonstrations
(:func:`held_out_scores`: leave one out, learn from the rest, score the one left out): their deviations, a mean of
squared whitened residuals, are right-skewed (a few demonstrators write far from the rest); their logarithms are
close to normal, and :func:`threshold_of` is the one-sided (1 − α) prediction bound for one more genuine
demonstration's log deviation (Student's t with n − 1 degrees of freedom, the spread widened by √(1 + 1/n) for the
mean's own uncertainty). α is the fraction of genuine demonstrations the test may reject (:data:`ALPHA`). A
demonstration whose deviation from its best skill exceeds that skill's threshold is "none of these".

Skill files calibrated by an earlier dbnimit hold a threshold on the score itself (``statistic: score``); they are
still read and applied as such (the score at least the threshold).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np
from scipy import stats

from ..demonstration import Demonstration
from ..errors import DataError
from ..learning.skill import Skill
from .likelihood import BAND, WARP_SIGMA, SkillScore, score

__all__ = ["Recognition", "recognize", "held_out_scores", "threshold_of", "calibrate", "ALPHA"]

ALPHA = 0.05
"""The fraction of genuine demonstrations the "none of these" test may reject (one-sided, per skill)."""


@dataclass(frozen=True)
class Recognition:
    """The skills ranked by score (best first), the best one's name (None: "none of these"), its margin over
    the second (nats per slice and dimension) and the threshold it was held to (None: no threshold known): the
    largest deviation the best skill accepts (``statistic`` "deviation"), or the lowest score ("score")."""

    ranking: list[SkillScore]
    best: str | None
    margin: float
    threshold: float | None
    inapplicable: dict[str, str] = field(default_factory=dict)
    """Skills the demonstration cannot be scored under (name -> why: another dimension, an object it lacks, no
    joint angles), left out of the ranking."""
    statistic: str = "deviation"

    @property
    def none_of_these(self) -> bool:
        """True when the demonstration is not typical of its best skill (past that skill's threshold)."""
        return self.best is None

    def table(self) -> str:
        """The ranking as a text table (name, score, fit, alignment cost, deviation)."""
        lines = [f"{'skill':<20} {'score':>9} {'fit':>9} {'align':>7} {'dev':>7}"]
        for s in self.ranking:
            lines.append(f"{s.name:<20} {s.score:9.3f} {s.fit:9.3f} {s.alignment:7.3f} {s.deviation:7.3f}")
        verdict = "none of these" if self.best is None else self.best
        limit = "" if self.threshold is None else (
            f", deviation at most {self.threshold:.3f}" if self.statistic == "deviation"
            else f", score at least {self.threshold:.3f}")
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

    ``threshold``: the largest deviation accepted, one number for every skill or one per name; default each
    skill's own calibrated threshold (``skill.recognition``, see :func:`calibrate`), none if it has none.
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
    statistic = "deviation"
    if isinstance(threshold, Mapping):
        limit = threshold.get(best.name)
    elif threshold is not None:
        limit = float(threshold)
    else:
        own = dict(items)[best.name].recognition or {}
        limit, statistic = own.get("threshold"), own.get("statistic", "score")
    if limit is None:
        accepted = True
    elif statistic == "deviation":
        accepted = best.deviation <= limit
    else:
        accepted = best.score >= limit
    return Recognition(ranking=ranking, best=best.name if accepted else None, margin=float(margin),
                       threshold=None if limit is None else float(limit), inapplicable=inapplicable,
                       statistic=statistic)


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


def held_out_scores(learn_skill, demos: Sequence[Demonstration], **kwargs) -> list[SkillScore]:
    """Leave-one-out: each demo scored under the skill ``learn_skill(others)`` learned without it."""
    demos = list(demos)
    if len(demos) < 3:
        raise DataError(f"held-out scores: expected at least 3 demonstrations, got {len(demos)}")
    return [score(d, learn_skill(demos[:i] + demos[i + 1:]), **kwargs) for i, d in enumerate(demos)]


def threshold_of(deviations: Sequence[float], alpha: float = ALPHA) -> float:
    """The largest deviation a genuine demonstration is expected to reach with probability 1 − ``alpha``, from the
    held-out ``deviations`` (n ≥ 2) of the skill's own demonstrations: exp(m + t_{n−1}(1 − α) · s · √(1 + 1/n)),
    m and s the mean and standard deviation of their logarithms (the module docstring)."""
    d = np.asarray(deviations, dtype=float)
    if d.ndim != 1 or d.size < 2 or not np.all(np.isfinite(d)) or not np.all(d > 0):
        raise DataError(f"threshold: expected at least 2 positive finite held-out deviations, got {d.tolist()}")
    if not 0.0 < alpha < 0.5:
        raise DataError(f"threshold: alpha: expected a fraction in (0, 0.5), got {alpha!r}")
    x = np.log(d)
    n = x.size
    bound = x.mean() + stats.t.ppf(1.0 - alpha, n - 1) * x.std(ddof=1) * np.sqrt(1.0 + 1.0 / n)
    return float(np.exp(bound))


def calibrate(skill: Skill, task, demos: Sequence[Demonstration], alpha: float = ALPHA, **kwargs) -> Skill:
    """``skill`` with its "none of these" threshold learned from ``demos`` (the ones it was learned from): their
    leave-one-out deviations under ``learn(task, others)`` give :func:`threshold_of`; stored in
    ``skill.recognition`` (``threshold``, ``held_out_scores``: the held-out deviations, ``statistic``)."""
    from ..learning import learn

    held = held_out_scores(lambda ds: learn(task, ds), demos, **kwargs)
    deviations = [float(h.deviation) for h in held]
    skill.recognition = {"threshold": threshold_of(deviations, alpha), "held_out_scores": deviations,
                         "statistic": "deviation"}
    return skill
