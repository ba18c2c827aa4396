"""Inference in the DBN of thesis §5.1.2: the per-slice problem, its factor graph, batch and iSAM2 MAP.

See docs/inference.md. By role: :mod:`.adapter` (Skill + Scene + robot → :class:`.problem.Problem`, with the
start model of :mod:`.start_model`), :mod:`.batch` (the LM core), :mod:`.constraints` (the hard-constraint
strategy: an augmented Lagrangian inside the LM), :mod:`.replanning` (the iSAM2 holder and the replanner),
:mod:`.judge` (collision along the sweep, joint range, constraints met), :mod:`.nll` (the one score).
"""
