"""dbnimit.ik (being built)."""
