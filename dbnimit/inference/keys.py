"""gtsam keys of the DBN's variables: q_t (the configuration of slice t) and x_i (object variable i).

Their own module so that factor types can name q_t without importing the graph builder.
"""

from __future__ import annotations

import gtsam

__all__ = ["q_key", "x_key"]


def q_key(t: int) -> int:
    """Key of q_t (prints as 'q<t>')."""
    return gtsam.symbol("q", int(t))


def x_key(i: int) -> int:
    """Key of object variable i (prints as 'x<i>')."""
    return gtsam.symbol("x", int(i))
