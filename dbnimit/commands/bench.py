"""``dbnimit bench NAME``: run one benchmark of :mod:`dbnimit.bench` (the repository's bench/ folder)."""

from __future__ import annotations

import argparse
import importlib
import pkgutil

NAME = "bench"
HELP = "Run a benchmark (results are printed; see docs/benchmarks.md)."


def _bench_modules():
    from .. import bench

    for info in sorted(pkgutil.iter_modules(bench.__path__), key=lambda m: m.name):
        if not info.name.startswith("_"):
            yield importlib.import_module(f"{bench.__name__}.{info.name}")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="benchmark", metavar="BENCHMARK", required=True)
    for module in _bench_modules():
        p = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_bench_run=module.run)


def run(args: argparse.Namespace) -> int:
    return args._bench_run(args)
