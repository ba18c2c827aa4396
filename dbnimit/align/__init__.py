"""dbnimit.align (being built)."""
