"""dbnimit.robots (being built)."""
