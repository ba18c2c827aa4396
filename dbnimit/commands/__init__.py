"""Sub-commands of the ``dbnimit`` CLI, one module each (see :mod:`dbnimit.cli`)."""
