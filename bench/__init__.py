"""Benchmarks, installed as ``dbnimit.bench`` and run by ``dbnimit bench NAME``.

A benchmark module defines ``NAME``, ``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``.
Speed is always reported as ratios against a baseline run in the same process; measured tables
are copied into docs/benchmarks.md.
"""
