"""Import ``dbnimit`` straight from its source tree: map the sub-packages kept outside ``dbnimit/``.

The repository keeps ``factors/``, ``tasks/`` and ``bench/`` at its top level, installed as
``dbnimit.factors``, ``dbnimit.tasks`` and ``dbnimit.bench`` (``[tool.setuptools.package-dir]`` in
pyproject.toml). Python run in the repository root finds the source folder ``dbnimit/`` before any
installed copy, and in that folder those sub-packages do not exist. When this package is imported from
a source tree (its parent folder holds dbnimit's pyproject.toml), :func:`install` adds an import finder
that serves each mapped sub-package from the folder pyproject.toml names: the mapping is read from
that one file, never repeated here. An installed package (no pyproject.toml beside it) is left alone.
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import sys
from pathlib import Path

__all__ = ["install", "source_mapping"]


def source_mapping(root: Path) -> dict[str, Path]:
    """``{"dbnimit.factors": root / "factors", ...}`` from ``root/pyproject.toml`` (empty if it is not dbnimit's)."""
    pyproject = root / "pyproject.toml"
    if not pyproject.is_file():
        return {}
    import tomllib

    try:
        meta = tomllib.loads(pyproject.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return {}
    if meta.get("project", {}).get("name") != "dbnimit":
        return {}
    folders = meta.get("tool", {}).get("setuptools", {}).get("package-dir", {})
    return {name: root / folder for name, folder in folders.items()
            if name.startswith("dbnimit.") and (root / folder / "__init__.py").is_file()}


class _SourceTreeFinder(importlib.abc.MetaPathFinder):
    """Finds the mapped sub-packages (their own modules are then found through their ``__path__``)."""

    def __init__(self, mapping: dict[str, Path]) -> None:
        self.mapping = mapping

    def find_spec(self, fullname, path=None, target=None):
        folder = self.mapping.get(fullname)
        if folder is None:
            return None
        return importlib.util.spec_from_file_location(fullname, folder / "__init__.py",
                                                      submodule_search_locations=[str(folder)])


def install(package_file: str) -> None:
    """Add the finder when the package at ``package_file`` (its ``__init__.py``) lies in a source tree."""
    here = Path(package_file).resolve().parent
    mapping = {name: folder for name, folder in source_mapping(here.parent).items()
               if not (here / name.split(".", 1)[1]).exists()}
    if mapping and not any(isinstance(f, _SourceTreeFinder) for f in sys.meta_path):
        sys.meta_path.append(_SourceTreeFinder(mapping))
