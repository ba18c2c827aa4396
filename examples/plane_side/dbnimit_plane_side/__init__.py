"""A tiny plug-in package for dbnimit: the factor type ``plane_side`` (module :mod:`.plane_side`).

Its pyproject.toml declares the entry point ``plane_side`` in the group ``dbnimit.factors``; once
installed (``pip install examples/plane_side``), task files and settings name ``plane_side`` like a
shipped factor type (docs/new_factor.md, "A plug-in package").
"""
