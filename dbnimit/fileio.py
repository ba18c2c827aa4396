"""Safe file I/O: atomic writes, output-path checks and pickle-free NPZ/YAML reading with clear errors.

Every file dbnimit writes goes through :func:`atomic_write`: the data goes to an unnamed file in
the target's folder (Linux ``O_TMPFILE``; a kill leaves nothing visible), is fsynced and then
linked into place under a short-lived temporary name and renamed over the target. Where unnamed
files are not supported, a named temporary ``.NAME.PID.<random>.tmp`` is used instead; it is
removed on any exception (SIGTERM included, see :mod:`dbnimit.cli`) and, after a SIGKILL, by the
next write into that folder (its process is gone). New files get the mode the umask allows
(``0o666 & ~umask``), like any other program's files.

Output paths are checked before any work (:func:`check_output_file`, :func:`check_output_dir`),
so a wrong ``-o`` fails in a second, not after a long computation.
"""

from __future__ import annotations

import errno
import io
import json
import os
import re
import tempfile
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import yaml

from .errors import ConfigError, DataError, PathError

__all__ = ["atomic_write", "atomic_write_bytes", "save_npz", "load_npz", "load_yaml", "parse_yaml", "write_json",
           "check_output_file", "check_output_dir", "existing_results", "remove_results",
           "sweep_stale_temporaries", "YamlLoader", "MAX_YAML_BYTES"]

MAX_YAML_BYTES = 4 * 1024 * 1024
"""Largest YAML file read (task, scene, camera, marker files are a few kB)."""

_TEMP_PATTERN = re.compile(r"^\..+\.(\d+)\.[A-Za-z0-9_]{8}\.tmp$")


# --------------------------------------------------------------------------------------- writing
def _umask() -> int:
    """The process's current umask (read and restored at once)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _pid_alive(pid: int) -> bool:
    """True when a process with this id exists on this machine (our own included)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def sweep_stale_temporaries(folder: str | os.PathLike) -> list[Path]:
    """Remove the temporaries an earlier, killed dbnimit process left in ``folder``; returns them.

    Only names of :func:`atomic_write`'s pattern (``.NAME.PID.<random>.tmp``) whose process no longer
    exists are removed, so a concurrent writer's file is never touched.
    """
    folder = Path(folder)
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        m = _TEMP_PATTERN.match(entry.name)
        if m and entry.is_file(follow_symlinks=False) and not _pid_alive(int(m.group(1))):
            try:
                os.unlink(entry.path)
                removed.append(Path(entry.path))
            except OSError:
                pass
    return removed


def _temp_name(path: Path) -> Path:
    """A fresh temporary name next to ``path`` carrying this process's id (for the sweep)."""
    token = os.urandom(6).hex()[:8]
    return path.parent / f".{path.name}.{os.getpid()}.{token}.tmp"


def _open_unnamed(folder: Path) -> int | None:
    """An unnamed writable file in ``folder`` (O_TMPFILE), or None where the system has none."""
    flag = getattr(os, "O_TMPFILE", None)
    if flag is None or not os.path.isdir("/proc/self/fd"):
        return None
    try:
        return os.open(folder, flag | os.O_RDWR | getattr(os, "O_CLOEXEC", 0), 0o666)
    except OSError as exc:
        if exc.errno in (errno.EOPNOTSUPP, errno.EISDIR, errno.EINVAL, errno.ENOENT):
            return None
        raise


def _link_unnamed(fd: int, name: Path) -> None:
    """Give the unnamed file ``fd`` the name ``name`` (linkat through /proc, following the fd link)."""
    proc = os.open("/proc", os.O_RDONLY)
    try:
        os.link(f"self/fd/{fd}", name, src_dir_fd=proc, follow_symlinks=True)
    finally:
        os.close(proc)


def _copy_to_named(f: io.BufferedRandom, name: Path) -> None:
    """Copy the unnamed file ``f`` into a new file ``name`` (mode from the umask), fsynced."""
    f.seek(0)
    fd = os.open(name, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0), 0o666)
    with os.fdopen(fd, "wb") as out:
        while chunk := f.read(1 << 20):
            out.write(chunk)
        out.flush()
        os.fsync(out.fileno())


def _fsync_folder(folder: Path) -> None:
    """Make a rename in ``folder`` durable (ignored where folders cannot be opened)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _check_not_directory(path: Path) -> None:
    """PathError when the target of a write is an existing directory (os.replace would fail late)."""
    if path.is_dir():
        raise PathError(f"{path}: expected a file to write, got an existing directory")


def atomic_write(path: str | os.PathLike, write: Callable[[io.BufferedWriter], None]) -> Path:
    """Call ``write(fileobj)`` on an unnamed (or temporary) file next to ``path`` and move it into place."""
    path = Path(path)
    _check_not_directory(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise PathError(f"{path}: expected a path inside a folder, but {path.parent} is a file") from None
    sweep_stale_temporaries(path.parent)
    fd = _open_unnamed(path.parent)
    tmp: Path | None = None
    if fd is None:
        # mkstemp's name (.NAME.PID.<random>.tmp) matches the sweep's pattern; its mode is 0600
        fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.{os.getpid()}.", suffix=".tmp")
        tmp = Path(name)
        os.chmod(tmp, 0o666 & ~_umask())
    try:
        with os.fdopen(fd, "w+b") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
            if tmp is None:
                tmp = _temp_name(path)
                try:
                    _link_unnamed(f.fileno(), tmp)
                except OSError:              # /proc not usable: copy into a named temporary instead
                    _copy_to_named(f, tmp)
        os.replace(tmp, path)
        tmp = None
        _fsync_folder(path.parent)
    finally:
        if tmp is not None and os.path.lexists(tmp):
            os.unlink(tmp)
    return path


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically."""
    return atomic_write(path, lambda f: f.write(data))


def write_json(path: str | os.PathLike, obj: Any) -> Path:
    """Write ``obj`` as indented JSON, atomically."""
    return atomic_write_bytes(path, (json.dumps(obj, indent=2, sort_keys=False) + "\n").encode())


def save_npz(path: str | os.PathLike, arrays: dict[str, np.ndarray]) -> Path:
    """Save arrays to a compressed NPZ atomically; object arrays are refused (they would need pickle)."""
    for key, value in arrays.items():
        if np.asarray(value).dtype == object:
            raise DataError(f"{path}: field {key!r} would need pickle; expected a numeric or string array")
    return atomic_write(path, lambda f: np.savez_compressed(f, **arrays))


# ------------------------------------------------------------------------------- path checks
def _nearest_existing(path: Path) -> Path:
    """``path`` itself or its nearest ancestor that exists (what a mkdir -p would start from)."""
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _check_creatable(path: Path, option: str, shown: Path | None = None) -> None:
    """PathError unless files can be created in folder ``path`` (or the folder it would be made in);
    messages name ``shown`` (default ``path``)."""
    base = _nearest_existing(path)
    path = shown if shown is not None else path
    if not base.is_dir():
        raise PathError(f"{path}: {option}: expected a path inside a folder, but {base} is a file")
    try:
        with tempfile.TemporaryFile(dir=base):
            pass
    except OSError as exc:
        raise PathError(f"{path}: {option}: expected a writable place, but {base} is not writable "
                        f"({exc.strerror or exc})") from None


def check_output_file(path: str | os.PathLike, option: str = "-o") -> Path:
    """Check before any work that ``path`` can be written as a file (not a directory, writable place)."""
    path = Path(path)
    if path.is_dir():
        raise PathError(f"{path}: {option}: expected a file to write, got an existing directory")
    if not path.name or path.name in (".", ".."):
        raise PathError(f"{path}: {option}: expected a file name, got a folder path")
    _check_creatable(path.parent, option, shown=path)
    return path


def existing_results(folder: Path, results: Sequence[str]) -> list[Path]:
    """Files in ``folder`` matching the glob patterns ``results`` (what an earlier run wrote)."""
    if not folder.is_dir():
        return []
    return sorted({p for pattern in results for p in folder.glob(pattern) if p.is_file()})


def check_output_dir(path: str | os.PathLike, option: str, results: Sequence[str], overwrite: bool = False) -> Path:
    """Check an output folder before any work: a folder (or creatable), writable, and holding no
    earlier results (files matching ``results``) unless ``overwrite``."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise PathError(f"{path}: {option}: expected a folder, got an existing file")
    _check_creatable(path, option)
    old = existing_results(path, results)
    if old and not overwrite:
        shown = ", ".join(str(p.relative_to(path)) for p in old[:4]) + (", ..." if len(old) > 4 else "")
        raise PathError(f"{path}: {option}: expected a new folder or one without earlier results, found {len(old)} "
                        f"({shown}); pass --overwrite to replace them, or choose another folder")
    sweep_stale_temporaries(path)
    return path


def remove_results(folder: str | os.PathLike, results: Sequence[str]) -> list[Path]:
    """Delete an earlier run's results in ``folder`` (files matching ``results``); returns them."""
    old = existing_results(Path(folder), results)
    for p in old:
        p.unlink(missing_ok=True)
    return old


# ---------------------------------------------------------------------------------------- NPZ
def load_npz(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Load every array of an NPZ file without pickle; a missing, foreign or corrupted file is a DataError."""
    path = Path(path)
    if path.is_dir():
        raise DataError(f"{path}: expected an NPZ file, got a directory")
    if not path.is_file():
        raise DataError(f"{path}: file not found")
    try:
        with open(path, "rb") as f:
            magic = f.read(4)
    except OSError as exc:
        raise DataError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if magic[:4] != b"PK\x03\x04":
        kind = "a single .npy array" if magic[:4] == b"\x93NUM" else ("an empty file" if not magic else "other data")
        raise DataError(f"{path}: not a readable NPZ file: expected a zip archive of arrays, got {kind}")
    try:
        with np.load(path, allow_pickle=False) as data:
            out = {}
            for key in data.files:
                value = data[key]
                if not isinstance(value, np.ndarray):   # numpy returns a member that is not .npy as raw bytes
                    raise DataError(f"{path}: {key}: not a readable NPZ file: expected a .npy array in the archive, "
                                    f"got {len(value)} bytes of other data")
                out[key] = value
            return out
    except DataError:
        raise
    except MemoryError:
        raise DataError(f"{path}: not a readable NPZ file: corrupted (an array declares a size too large to read)") from None
    except Exception as exc:  # noqa: BLE001 - only the file's bytes are parsed here: any failure means corrupted
        raise DataError(f"{path}: not a readable NPZ file: corrupted ({type(exc).__name__}: {exc})") from None


# --------------------------------------------------------------------------------------- YAML
class YamlLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` with two fixes: a duplicate key is an error (it would silently replace
    the earlier block), and YAML 1.2 floats such as ``1e-6`` (no dot) are numbers, not strings."""


def _construct_mapping(loader: YamlLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    """Build a mapping, refusing keys given twice (with the line of each)."""
    loader.flatten_mapping(node)
    seen: dict[Any, int] = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=True)
        try:
            hash(key)
        except TypeError:
            continue   # construct_mapping reports the unhashable key
        if key in seen:
            raise _DuplicateKey(key, seen[key] + 1, key_node.start_mark.line + 1)
        seen[key] = key_node.start_mark.line
    return loader.construct_mapping(node, deep=deep)


class _DuplicateKey(yaml.YAMLError):
    """A mapping key given twice."""

    def __init__(self, key: Any, first_line: int, line: int) -> None:
        """The key and the (1-based) lines of its first and second occurrence."""
        super().__init__(f"{key}")
        self.key, self.first_line, self.line = key, first_line, line


YamlLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
YamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def parse_yaml(text: str, source: str = "<string>") -> Any:
    """Parse YAML text with :class:`YamlLoader` (safe: plain data only); errors name ``source`` and the line."""
    try:
        loader = YamlLoader(text)  # a SafeLoader subclass: plain data only
        try:
            return loader.get_single_data()
        finally:
            loader.dispose()
    except _DuplicateKey as exc:
        raise ConfigError(f"{source}: {exc.key}: expected each key once, found it on line {exc.first_line} "
                          f"and again on line {exc.line}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{source}: invalid YAML{at}: {problem}") from None
    except RecursionError:
        raise ConfigError(f"{source}: expected YAML of reasonable nesting, got nesting too deep to read") from None


def load_yaml(path: str | os.PathLike) -> Any:
    """Read a UTF-8 YAML file safely (:func:`parse_yaml`); binary, non-UTF-8 or huge files are ConfigErrors."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{path}: expected a YAML file, got a directory")
    if not path.is_file():
        raise ConfigError(f"{path}: file not found")
    try:
        size = path.stat().st_size
        if size > MAX_YAML_BYTES:
            raise ConfigError(f"{path}: expected a YAML file of at most {MAX_YAML_BYTES // 1024} kB, got {size // 1024} kB")
        data = path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if b"\x00" in data:
        raise ConfigError(f"{path}: expected a YAML text file, got binary data (a NUL byte at offset {data.index(0)})")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: expected UTF-8 text, found byte 0x{data[exc.start]:02x} at offset {exc.start} "
                          f"(save the file as UTF-8)") from None
    return parse_yaml(text, str(path))

