"""Resumable, checksum-verified downloads of single files (HTTP(S) or a local copy).

A file is fetched into ``NAME.part`` beside its destination; an interrupted download keeps its
``.part`` and the next call asks the server for the rest (an HTTP ``Range`` request; a server that
answers with the whole file restarts it). Only a file whose SHA-256 equals the pinned one is
renamed into place: anything else is removed and refused with a DataError naming the file.
"""

from __future__ import annotations

import hashlib
import http.client
import os
import shutil
import urllib.error
import urllib.request
from pathlib import Path
from typing import Callable

from ..errors import DataError

__all__ = ["sha256_of", "download", "copy_verified", "verify"]

_CHUNK = 64 * 1024
_TIMEOUT_S = 30.0


def sha256_of(path: str | os.PathLike) -> str:
    """Hex SHA-256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(_CHUNK), b""):
            digest.update(block)
    return digest.hexdigest()


def verify(path: Path, sha256: str, what: str) -> None:
    """DataError (and the file removed) unless ``path`` has the pinned SHA-256."""
    got = sha256_of(path)
    if got != sha256:
        path.unlink(missing_ok=True)
        raise DataError(f"{what}: checksum mismatch: expected sha256 {sha256}, got {got} (file refused and removed; "
                        "run the command again to download it afresh)")


def _progress(total: int | None, initial: int, label: str, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="B", unit_scale=True, desc=label, leave=False,
                disable=None if enabled else True)


def download(url: str, dest: Path, sha256: str, size: int | None = None, *, progress: bool = True,
             opener: Callable = urllib.request.urlopen) -> Path:
    """Download ``url`` to ``dest`` (resuming ``dest.part``), check its SHA-256 and move it into place.

    A ``dest`` already present with the right checksum is kept as is. Network failures leave the
    ``.part`` for the next call and raise a DataError naming the URL.
    """
    if dest.is_file() and sha256_of(dest) == sha256:
        return dest
    dest.parent.mkdir(parents=True, exist_ok=True)
    part = dest.with_name(dest.name + ".part")
    have = part.stat().st_size if part.is_file() else 0
    if size is not None and have > size:
        part.unlink()
        have = 0
    if size is None or have < size:
        request = urllib.request.Request(url, headers={"Range": f"bytes={have}-"} if have else {})
        try:
            with opener(request, timeout=_TIMEOUT_S) as response:
                status = getattr(response, "status", 200)
                if have and status != 206:      # the server sent the whole file: start again
                    have = 0
                length = response.headers.get("Content-Length")
                total = have + int(length) if length is not None and length.isdigit() else size
                with open(part, "ab" if have else "wb") as f, _progress(total, have, dest.name, progress) as bar:
                    for block in iter(lambda: response.read(_CHUNK), b""):
                        f.write(block)
                        bar.update(len(block))
        except urllib.error.HTTPError as exc:
            if exc.code == 416 and have:        # nothing left to send: the .part is complete (or too long)
                pass
            else:
                raise DataError(f"{url}: download failed: HTTP {exc.code} {exc.reason}") from None
        except (urllib.error.URLError, http.client.HTTPException, OSError) as exc:
            reason = getattr(exc, "reason", None) or exc
            raise DataError(f"{url}: download interrupted ({reason}); {part.stat().st_size if part.exists() else 0} "
                            "bytes kept, run the command again to resume") from None
    if size is not None and part.stat().st_size < size:
        raise DataError(f"{url}: download incomplete: {part.stat().st_size} of {size} bytes kept in {part}; "
                        "run the command again to resume")
    verify(part, sha256, url)
    os.replace(part, dest)
    return dest


def copy_verified(source: Path, dest: Path, sha256: str) -> Path:
    """Copy a local file to ``dest`` after checking its SHA-256 (an offline install)."""
    if sha256_of(source) != sha256:
        raise DataError(f"{source}: checksum mismatch: expected sha256 {sha256}, got {sha256_of(source)} "
                        "(not the pinned file; refused)")
    dest.parent.mkdir(parents=True, exist_ok=True)
    part = dest.with_name(dest.name + ".part")
    shutil.copyfile(source, part)
    verify(part, sha256, str(source))
    os.replace(part, dest)
    return dest
