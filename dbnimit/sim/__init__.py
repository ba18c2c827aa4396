"""dbnimit.sim (being built)."""
