"""Writing a rendered run as a recording a real camera would give: frames, camera.yaml, markers.yaml.

The folder can be fed to ``dbnimit record FOLDER/frames --intrinsics FOLDER/camera.yaml --markers
FOLDER/markers.yaml`` (at the run's fps), which reproduces :func:`dbnimit.demonstrator.perceive`.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import yaml

from ..errors import DataError
from ..fileio import atomic_write_bytes
from ..perception.marker_map import MarkerMap
from ..poses import matrix_to_pose
from .perceive import camera_intrinsics

__all__ = ["camera_yaml", "marker_map_yaml", "write_run_files"]


def _pose_dict(T: np.ndarray) -> dict:
    p, q = matrix_to_pose(T)
    return {"position": [float(v) for v in p], "orientation": [float(v) for v in q]}


def camera_yaml(camera) -> dict:
    """The camera as ``load_camera`` reads it: intrinsics, zero distortion, world_T_camera."""
    intr = camera_intrinsics(camera)
    return {"fx": intr.fx, "fy": intr.fy, "cx": intr.cx, "cy": intr.cy, "width": intr.width, "height": intr.height,
            "dist": [0.0] * 5, "world_T_camera": _pose_dict(camera.world_T_camera)}


def marker_map_yaml(marker_map: MarkerMap) -> dict:
    """The marker map in the YAML layout of ``load_marker_map`` (explicit per-marker poses)."""
    compounds = {}
    for name, compound in marker_map.compounds.items():
        lengths = {compound.marker_lengths.get(i, marker_map.default_length) for i in compound.compound_T_markers}
        if len(lengths) != 1:
            raise DataError(f"marker map: compound {name!r} mixes marker sizes {sorted(lengths)}; the YAML holds one per compound")
        compounds[name] = {"marker_length": float(lengths.pop()),
                           "markers": {int(i): _pose_dict(T) for i, T in sorted(compound.compound_T_markers.items())}}
    return {"format_version": 1, "dictionary": marker_map.dictionary_name, "marker_length": marker_map.default_length,
            "compounds": compounds, "effector": marker_map.effector, "arm": dict(marker_map.arm)}


def write_run_files(run, folder: str | Path) -> Path:
    """Write ``run``'s frames (``frames/frame_0000.png`` ...), ``camera.yaml`` and ``markers.yaml`` to ``folder``."""
    folder = Path(folder)
    for k, image in enumerate(run.frames):
        ok, data = cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
        if not ok:
            raise DataError(f"{folder}: frame {k} could not be encoded as PNG")
        atomic_write_bytes(folder / "frames" / f"frame_{k:04d}.png", data.tobytes())
    atomic_write_bytes(folder / "camera.yaml", yaml.safe_dump(camera_yaml(run.camera), sort_keys=False).encode())
    atomic_write_bytes(folder / "markers.yaml", yaml.safe_dump(marker_map_yaml(run.marker_map), sort_keys=False).encode())
    return folder
