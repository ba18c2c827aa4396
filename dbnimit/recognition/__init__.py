"""Recognition (thesis §7.2): which learned skill a new demonstration shows, or "none of these".

    result = dbnimit.recognize(demo, {"pick": pick_skill, "pour": pour_skill})
    result.best, result.margin, print(result.table())

Modules: :mod:`.likelihood` (the log-likelihood of a demonstration under a skill's DBN, aligned),
:mod:`.recognize` (ranking, thresholds from held-out demonstrations), :mod:`.baselines` (DTW
nearest neighbour and HMM likelihood, for the benchmark).
"""

from __future__ import annotations

from .likelihood import SkillScore, score
from .recognize import ALPHA, Recognition, calibrate, held_out_scores, recognize, threshold_of

__all__ = ["ALPHA", "Recognition", "SkillScore", "calibrate", "held_out_scores", "recognize", "score", "threshold_of"]
