"""Inference in the DBN of thesis §5.1.2: the per-slice problem, its factor graph, batch and iSAM2 MAP.

See docs/inference.md. Entry points: :func:`dbnimit.reproduce` (dbnimit/reproduction.py),
:func:`.adapter.from_skill` (Skill + Scene + robot → :class:`.problem.Problem`),
:class:`.batch.BatchSolver`, :class:`.incremental.IncrementalSolver`, :func:`.nll.nll`.
"""
