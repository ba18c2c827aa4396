"""dbnimit: robot imitation learning as inference in a dynamic Bayesian network.

The public API (see docs/architecture.md)::

    import dbnimit as dbn
    task = dbn.Task.load("tasks/pick_and_place.yaml")
    demos = dbn.load_demonstrations("demos/")
    skill = dbn.learn(task, demos)
    plan = dbn.reproduce(skill, scene, method="batch")

Names are imported lazily so ``import dbnimit`` and the CLI start fast (gtsam and pybullet are
loaded only by the modules that need them).
"""

from __future__ import annotations

import importlib
from typing import Any

from . import _source_tree
from .errors import ConfigError, DataError, DbnimitError, RobotModelError, SceneError

_source_tree.install(__file__)   # run from the repository root: serve dbnimit.factors/.tasks/.bench from there

__version__ = "0.1.0"

# public name -> module that defines it
_LAZY: dict[str, str] = {
    "Demonstration": "dbnimit.demonstration",
    "Trajectory": "dbnimit.demonstration",
    "load_demonstrations": "dbnimit.demonstration",
    "save_demonstrations": "dbnimit.demonstration",
    "Task": "dbnimit.task",
    "learn": "dbnimit.learning",
    "Skill": "dbnimit.learning",
    "Scene": "dbnimit.scene",
    "Sphere": "dbnimit.scene",
    "Box": "dbnimit.scene",
    "Cylinder": "dbnimit.scene",
    "Capsule": "dbnimit.scene",
    "Convex": "dbnimit.scene",
    "reproduce": "dbnimit.reproduction",
    "recognize": "dbnimit.recognition",
    "Plan": "dbnimit.reproduction",
}

__all__ = sorted(
    ["DbnimitError", "ConfigError", "DataError", "RobotModelError", "SceneError", "__version__", *_LAZY]
)


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'dbnimit' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
