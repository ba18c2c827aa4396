"""dbnimit.execution: a Plan run on the simulated Zora, new contexts per task, and success metrics.

- :mod:`.contexts` — the scene of each thesis task in Zora's workspace (default and random new ones);
- :mod:`.execute` — run a Plan in :class:`dbnimit.sim.World`, closing the gripper where the learned
  grasp probability crosses 0.5, and log what happened;
- :mod:`.success` — per-task success measured in the simulator (thesis chapter 6);
- :mod:`.plan_io`, :mod:`.scene_io` — the Plan NPZ and Scene YAML file formats.
"""

from __future__ import annotations

from .contexts import TASKS, Context, default_context, sample_context, sample_contexts
from .execute import Execution, execute
from .success import evaluate

__all__ = ["TASKS", "Context", "default_context", "sample_context", "sample_contexts", "Execution", "execute",
           "evaluate"]
