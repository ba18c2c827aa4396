"""Sizes and names of the shipped thesis tasks (tasks/*.yaml) that the benches and tests place things by: read from
the task files, kept out of the library (whose code takes every size from the task it is given)."""

from __future__ import annotations

import numpy as np


def _shipped(name: str):
    from dbnimit import tasks
    from dbnimit.task import Task

    return Task.load(tasks.path(name))


TABLE_TOP = _shipped("pick_and_place").layout.table.top
"""Height (m) of the table top in the shipped thesis tasks."""
OBJECT_HALF = np.asarray(_shipped("pick_and_place").bodies["object"].size) / 2
BOTTLE_HALF = np.asarray(_shipped("pouring").bodies["bottle"].size) / 2
GLASS_HALF = np.asarray(_shipped("pouring").bodies["glass"].size) / 2
"""Half extents of the shipped tasks' pick-and-place box, bottle and glass."""
CORNERS = tuple(_shipped("whiteboard").frames)
"""Names of the shipped whiteboard's corner frames (upper-left, upper-right, lower-right, lower-left)."""
