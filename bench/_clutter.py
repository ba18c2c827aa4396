"""The cluttered shelf's geometry lives in the library (:mod:`dbnimit.execution.clutter`); kept here by name for the
benchmarks that import it."""

from dbnimit.execution.clutter import segment_distance_2d, shelf_clutter  # noqa: F401
