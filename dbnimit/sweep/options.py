"""The ``--workers N`` and ``--ray [ADDRESS]`` options every parallel command shares."""

from __future__ import annotations

import argparse

__all__ = ["add_parallel_arguments", "parallel_kwargs"]


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number of workers, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected at least 1 worker, got {value}")
    return value


def add_parallel_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--workers`` and ``--ray`` (docs/sweeps.md)."""
    parser.add_argument("--workers", type=_positive, default=None, metavar="N",
                        help="local worker processes (default: all cores; 1 = in this process); with --ray and "
                             "no address: the CPUs of the local Ray")
    parser.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                        help="run the items on Ray (pip install 'dbnimit[ray]'): no ADDRESS starts a local Ray, "
                             "'auto' joins the cluster this machine belongs to, ray://HOST:10001 a remote one")


def parallel_kwargs(args: argparse.Namespace) -> dict:
    """``workers`` and ``ray`` of :func:`dbnimit.sweep.run_items` from parsed options."""
    return {"workers": getattr(args, "workers", None), "ray": getattr(args, "ray", None)}
