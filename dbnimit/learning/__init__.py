"""dbnimit.learning (being built)."""
