"""One demonstration run of the synthetic demonstrator (its own module so that every way of
demonstrating, scripted or keyframed, builds the same record without importing the other)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..demonstration import Demonstration

if TYPE_CHECKING:
    from ..perception.marker_map import MarkerMap
    from ..sim.camera import Camera
    from .script import Realisation

__all__ = ["DemoRun"]


@dataclass
class DemoRun:
    """One demonstration: ground truth, camera frames (if rendered), the camera, marker map and scene context."""

    name: str
    task: str
    truth: Demonstration
    context: dict
    camera: Camera
    marker_map: MarkerMap
    frames: list[np.ndarray] = field(default_factory=list)   # RGB (H, W, 3) uint8 at ``times``
    times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    realisation: Realisation | None = None
    bodies: list[dict] = field(default_factory=list)
    spec: object = None          # the Task (task file) demonstrated
