"""Plug-ins from outside the package: factor types, predicates, robot profiles and demonstrator scripts of your own.

Two ways in, for each kind (``factors``, ``predicates``, ``robots``, ``demonstrators``):

- **entry points** of an installed distribution, in the groups ``dbnimit.factors``,
  ``dbnimit.predicates``, ``dbnimit.robots`` and ``dbnimit.demonstrators``: a factor type, predicate or
  demonstrator script names its module
  (``plane_side = "my_pkg.plane_side"``), a robot an object that is the path of its profile YAML
  (``my_arm = "my_pkg.robots:MY_ARM"``);
- **folders**: ``FOLDER/factors/NAME.py``, ``FOLDER/predicates/NAME.py``, ``FOLDER/robots/NAME.yaml``,
  ``FOLDER/demonstrators/NAME.py``,
  for each folder of ``$DBNIMIT_PLUGINS`` (``os.pathsep``-separated) and each folder given to
  :func:`add_folder` (a task file's plug-in folder).

The registries (:func:`dbnimit.factors.available`, :func:`dbnimit.predicates.available`,
:func:`dbnimit.robots.profile_names`, :func:`dbnimit.demonstrator.scripts.available`) list the plug-ins
beside the shipped ones; a shipped name always means the shipped one (a plug-in cannot replace it). A plug-in is
loaded when first named.
"""

from __future__ import annotations

import importlib.util
import os
import sys
from functools import lru_cache
from importlib import metadata
from pathlib import Path
from types import ModuleType
from typing import Any

from .errors import ConfigError

__all__ = ["KINDS", "GROUPS", "ENV_VAR", "add_folder", "folders", "names", "load", "origin", "refresh"]

KINDS = ("factors", "predicates", "robots", "demonstrators")
GROUPS = {kind: f"dbnimit.{kind}" for kind in KINDS}
"""The entry-point group of each kind."""
ENV_VAR = "DBNIMIT_PLUGINS"
_SUFFIX = {"factors": ".py", "predicates": ".py", "robots": ".yaml", "demonstrators": ".py"}
_added: list[Path] = []


def add_folder(folder: str | os.PathLike, source: str | None = None) -> Path:
    """Use the plug-ins of ``folder`` from now on (``source``: the file that names it, for errors)."""
    path = Path(folder).expanduser()
    if source is not None and not path.is_absolute():
        path = Path(source).parent / path
    if not path.is_dir():
        where = f"{source}: plugins" if source else "plugins"
        raise ConfigError(f"{where}: expected a folder of factors/, predicates/ or robots/, got {str(folder)!r} "
                          f"({path} is not a folder)")
    path = path.resolve()
    if path not in _added:
        _added.append(path)
        refresh()
    return path


def folders() -> list[Path]:
    """The plug-in folders in use: ``$DBNIMIT_PLUGINS``, then those added by :func:`add_folder`."""
    env = [Path(p).expanduser().resolve() for p in os.environ.get(ENV_VAR, "").split(os.pathsep) if p]
    return list(dict.fromkeys(env + _added))


def refresh() -> None:
    """Forget what was found (after installing a distribution or changing ``$DBNIMIT_PLUGINS`` at run time)."""
    _entry_points.cache_clear()
    importlib.invalidate_caches()


@lru_cache(maxsize=None)
def _entry_points(group: str) -> dict[str, metadata.EntryPoint]:
    return {ep.name: ep for ep in metadata.entry_points(group=group)}


def _folder_files(kind: str) -> dict[str, Path]:
    found: dict[str, Path] = {}
    for folder in folders():
        for path in sorted((folder / kind).glob(f"*{_SUFFIX[kind]}")):
            if not path.name.startswith("_"):
                found.setdefault(path.stem, path)
    return found


def _check_kind(kind: str) -> None:
    if kind not in KINDS:
        raise ValueError(f"plug-in kind {kind!r}: expected one of {KINDS}")


def names(kind: str) -> list[str]:
    """The plug-in names of ``kind`` (entry points and folders)."""
    _check_kind(kind)
    return sorted(set(_entry_points(GROUPS[kind])) | set(_folder_files(kind)))


def origin(kind: str, name: str) -> str:
    """Where plug-in ``name`` comes from, for messages: the entry point's value or the file."""
    eps = _entry_points(GROUPS[kind])
    if name in eps:
        return f"entry point {GROUPS[kind]}:{name} = {eps[name].value}"
    return str(_folder_files(kind).get(name, "?"))


def _module_from_file(kind: str, name: str, path: Path) -> ModuleType:
    module_name = f"dbnimit_plugins.{kind}.{name}"
    module = sys.modules.get(module_name)
    if module is not None and getattr(module, "__file__", None) == str(path):
        return module
    spec = importlib.util.spec_from_file_location(module_name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module
    try:
        spec.loader.exec_module(module)
    except Exception:
        sys.modules.pop(module_name, None)
        raise
    return module


def load(kind: str, name: str) -> Any:
    """The plug-in ``name`` of ``kind``: a module (factors, predicates, demonstrators) or the path of a profile YAML
    (robots)."""
    _check_kind(kind)
    eps = _entry_points(GROUPS[kind])
    if name in eps:
        try:
            obj = eps[name].load()
        except (ImportError, AttributeError) as exc:
            raise ConfigError(f"{kind} plug-in {name!r}: entry point {eps[name].value!r} does not load ({exc})") from None
    else:
        path = _folder_files(kind).get(name)
        if path is None:
            raise ConfigError(f"unknown {kind} plug-in {name!r}; available: {', '.join(names(kind)) or 'none'}")
        obj = path if kind == "robots" else _module_from_file(kind, name, path)
    if kind == "robots":
        obj = Path(obj() if callable(obj) else obj)
        if not obj.is_file():
            raise ConfigError(f"robots plug-in {name!r} ({origin(kind, name)}): expected the path of a profile YAML, "
                              f"got {str(obj)!r} (not a file)")
    elif not isinstance(obj, ModuleType):
        raise ConfigError(f"{kind} plug-in {name!r} ({origin(kind, name)}): expected a module, got {type(obj).__name__}")
    elif getattr(obj, "NAME", name) != name:
        raise ConfigError(f"{kind} plug-in {name!r} ({origin(kind, name)}): NAME = {obj.NAME!r}; expected {name!r}")
    return obj
