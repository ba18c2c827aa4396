"""``dbnimit data fetch NAME | --list``: download a public data set into the user cache and convert it.

``dbnimit data fetch pbdlib`` fetches the pbdlib 2-D human demonstrations (the files of a pinned
commit of pbdlib-python, each checked against its pinned SHA-256), resumes interrupted downloads,
and converts them into ``CACHE/pbdlib`` (the format of docs/data_format.md), where ``bench real``,
the examples and the tests look first. ``--from PATH`` installs from a local folder or archive
instead (no network); ``--mirror URL`` reads from another server with the same paths.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

NAME = "data"
HELP = "Download a public data set (pbdlib demonstrations) into the user cache: 'data fetch pbdlib', 'data fetch --list'."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("action", choices=["fetch"], help="what to do (fetch: download, verify and convert)")
    parser.add_argument("name", nargs="?", default=None, help="data set name (see --list)")
    parser.add_argument("--list", action="store_true", help="list the data sets, their source and where they are")
    parser.add_argument("--cache", type=Path, default=None,
                        help="cache folder (default: $DBNIMIT_DATA, else $XDG_CACHE_HOME/dbnimit or ~/.cache/dbnimit)")
    parser.add_argument("--from", dest="source", type=Path, default=None,
                        help="install from a local folder or .zip/.tar(.gz) archive of the upstream files (offline)")
    parser.add_argument("--mirror", default=None,
                        help="base URL of a mirror serving the upstream paths (default: $DBNIMIT_PBDLIB_MIRROR, "
                             "else the pinned upstream commit)")
    parser.add_argument("--letters", default=None,
                        help="pbdlib letters to convert, e.g. ABC or A-Z (default: A-M, the benchmarked set)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _letters(text: str | None) -> str | None:
    if text is None:
        return None
    text = text.strip().upper()
    if len(text) == 3 and text[1] == "-":
        return "".join(chr(c) for c in range(ord(text[0]), ord(text[2]) + 1))
    return text


def run(args: argparse.Namespace) -> int:
    from ..datasets import DATASETS, cache_folder, dataset
    from ..errors import ConfigError

    cache = cache_folder(args.cache)
    if args.list:
        for name in sorted(DATASETS):
            info = DATASETS[name].describe(cache)
            state = f"installed in {info['folder']}" if info["installed"] else f"not installed (would go to {info['folder']})"
            print(f"{name}: {info['repository']} at {info['commit'][:12]}, {info['files']} files, "
                  f"{info['bytes'] / 1e6:.1f} MB, licence {info['license']}; {state}")
        return 0
    if args.name is None:
        raise ConfigError(f"NAME: expected a data set name ({', '.join(sorted(DATASETS))}) or --list")
    module = dataset(args.name)
    if args.source is not None and args.mirror is not None:
        raise ConfigError("--from / --mirror: expected one source, got both")
    kwargs = {"mirror": args.mirror, "source": args.source, "progress": not args.quiet and sys.stderr.isatty()}
    letters = _letters(args.letters)
    if letters is not None:
        kwargs["letters"] = letters
    folder = module.fetch(cache, **kwargs)
    print(f"{args.name}: ready in {folder}")
    return 0
