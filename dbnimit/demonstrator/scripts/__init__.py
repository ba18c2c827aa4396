"""Scripted HAL demonstrators, one module per script, found by the name a task file's ``demonstrator.script`` gives.

Adding one is adding a module here, or a plug-in (:mod:`dbnimit.plugins`, kind ``demonstrators``: an
entry point in ``dbnimit.demonstrators`` or ``FOLDER/demonstrators/NAME.py``); nothing else to touch.
The protocol of a module::

    NAME: str                                     # == the module name
    def sample_context(rng) -> dict               # one demonstration's scene and variation (rng=None: nominal)
    def script(context) -> TaskScript             # what HAL does (dbnimit.demonstrator.script)
    def bodies(context) -> list[dict]             # the scene's bodies and markers (dbnimit.demonstrator.markers)
    def hand_T_tool() -> (4, 4) array             # the robot's tool in HAL's hand frame (dbnimit.execution.retarget)
    def synthetic(task, rng, k, samples) -> Demonstration   # optional: demonstration k made up in the tool's
                                                  # task space (dbnimit.execution.synthetic; task: the Task)

The task a script demonstrates is the Task handed in (its bodies, ranges and start), so a task file of
your own names a shipped script and brings its own scene.
"""

from __future__ import annotations

import importlib
import pkgutil
from types import ModuleType

from ...errors import ConfigError

__all__ = ["REQUIRED", "shipped", "available", "get"]

REQUIRED = ("sample_context", "script", "bodies", "hand_T_tool")
"""The functions every script module defines (``synthetic`` is optional)."""


def shipped() -> list[str]:
    """Names of the scripts of this package (its module names)."""
    return sorted(m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_"))


def available() -> list[str]:
    """Names of the installed scripts: this package's modules and the plug-ins (:mod:`dbnimit.plugins`)."""
    from ... import plugins

    return sorted(set(shipped()) | set(plugins.names("demonstrators")))


def get(name: str) -> ModuleType:
    """The module of script ``name``; an unknown name is a ConfigError listing the known ones."""
    if not isinstance(name, str) or name not in available():
        raise ConfigError(f"demonstrator.script: expected one of {', '.join(available())}, got {name!r}")
    if name in shipped():
        module = importlib.import_module(f"{__name__}.{name}")
    else:
        from ... import plugins

        module = plugins.load("demonstrators", name)
    missing = [f for f in REQUIRED if not callable(getattr(module, f, None))]
    if missing:
        raise ConfigError(f"demonstrator script {name!r}: module {module.__name__} defines no {', '.join(missing)}() "
                          f"(expected {', '.join(REQUIRED)}; docs/demonstrator.md)")
    return module
