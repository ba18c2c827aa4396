"""dbnimit.execution: a Plan run on the simulated robot, new contexts per task, and success metrics.

- :mod:`.contexts` — a task file's scene: its default context and random new ones, its variants;
- :mod:`.execute` — run a Plan in :class:`dbnimit.sim.World`, closing the gripper where the learned
  grasp probability crosses 0.5, and log what happened;
- :mod:`.success` — the task file's success predicates measured in the simulator;
- :mod:`.plan_io`, :mod:`.scene_io` — the Plan NPZ and Scene YAML file formats.
"""

from __future__ import annotations

from .contexts import Context, default_context, sample_context, sample_contexts, with_variant
from .execute import Execution, execute
from .success import evaluate

__all__ = ["Context", "default_context", "sample_context", "sample_contexts", "Execution", "execute",
           "evaluate", "with_variant"]
