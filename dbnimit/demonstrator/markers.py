"""Marker compounds on HAL and on the task objects, and the perception MarkerMap describing them.

Every marked body is one box whose faces carry ArUco markers (DICT_4X4_50). A box frame sits at
a fixed offset in its *carrier frame* — a HAL link, an object's frame, or the world — and the
compound of each carrier frame lists ``carrier_T_marker`` for its markers: for the arm segments
the carrier is the segment frame (x along the segment, as ``dbnimit.robots.load("hal")`` and
perception's HAL joint extraction expect), for the hand the hand frame (``hand_tcp``, the
effector), for objects the object frame of the demonstration. A face's marker is laid out as
``dbnimit.perception.compounds.face_T_marker`` describes (z = outward normal).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..perception.compounds import Compound, face_T_marker
from ..perception.marker_map import MarkerMap
from ..poses import pose_to_matrix

__all__ = ["DICTIONARY", "MARGIN", "MarkedBox", "hal_boxes", "object_boxes", "hand_T_forearm", "marker_map", "marker_length"]

DICTIONARY = "DICT_4X4_50"
MARGIN = 0.25   # white border of a printed marker on each side, as a fraction of its black square


def marker_length(face_side: float) -> float:
    """Side of the black square of a marker printed edge to edge on a square face of ``face_side``."""
    return float(face_side) / (1.0 + 2.0 * MARGIN)


@dataclass(frozen=True)
class MarkedBox:
    """A box with markers: ``carrier`` frame name, carrier_T_box (4, 4), half extents, face -> marker id."""

    name: str
    carrier: str
    carrier_T_box: np.ndarray
    half_extents: np.ndarray
    faces: dict[str, int]
    rgba: tuple[float, float, float, float] = (0.92, 0.92, 0.92, 1.0)
    compound: str | None = None          # the compound its markers belong to (None = carrier)
    marker_lengths: dict[str, float] = field(default_factory=dict)

    def face_side(self, face: str) -> float:
        """Side of the square marker region of a face: the smaller extent of that face."""
        axis = "xyz".index(face[1])
        others = [2.0 * self.half_extents[i] for i in range(3) if i != axis]
        return float(min(others))

    def carrier_T_markers(self) -> dict[int, np.ndarray]:
        """carrier_T_marker (4, 4) of every marker on this box."""
        return {mid: self.carrier_T_box @ face_T_marker(face, self.half_extents) for face, mid in self.faces.items()}


def hal_boxes() -> list[MarkedBox]:
    """Marker cubes on HAL: upper arm (ids 0-3), forearm (4-7) and the back of the hand (8-11)."""
    def at(x, y=0.0, z=0.0):
        return pose_to_matrix(np.array([x, y, z]))

    return [
        MarkedBox("upper_marks", "upper_arm", at(0.16), np.full(3, 0.06), {"+y": 0, "-y": 1, "+z": 2, "-z": 3}),
        MarkedBox("fore_marks", "forearm", at(0.13), np.full(3, 0.045), {"+y": 4, "-y": 5, "+z": 6, "-z": 7}),
        MarkedBox("hand_marks", "hand", at(-0.01, 0.0, 0.015 + 0.045), np.full(3, 0.045),
                  {"+z": 8, "+y": 9, "-y": 10, "+x": 11}),
    ]


def object_boxes(bodies: list[dict]) -> list[MarkedBox]:
    """MarkedBoxes of a task's body list (see the task modules' ``bodies``); tables are left out."""
    out = []
    for body in bodies:
        if body.get("kind") == "table":
            continue
        carrier = body.get("frame", body["name"])
        T = pose_to_matrix(np.asarray(body.get("offset", [0.0, 0.0, 0.0]), float), body.get("rotation"))
        out.append(MarkedBox(body["name"], carrier, T, np.asarray(body["half_extents"], float),
                             dict(body.get("faces", {})), tuple(body.get("rgba", (0.92, 0.92, 0.92, 1.0))),
                             compound=body.get("compound", carrier)))
    return out


def hand_T_forearm() -> np.ndarray:
    """The forearm frame in HAL's hand frame (the hand is rigid with the forearm; a fixed offset)."""
    import dbnimit.robots as robots
    from ..poses import invert_transform

    chain = robots.load("hal")
    frames = chain.fk(np.zeros(chain.n), all_links=True)
    return invert_transform(frames[-1]) @ frames[list(chain.link_names).index("forearm")]


def marker_map(boxes: list[MarkedBox]) -> MarkerMap:
    """The perception MarkerMap of these boxes: compounds ``upper`` (upper arm), ``hand`` (the effector:
    hand and forearm markers together, in the hand frame — they sit on one rigid body, and eight
    markers resolve the planar flip of a lone one) and one per object frame."""
    names = {"upper_arm": "upper", "forearm": "hand", "hand": "hand"}
    moved = {"forearm": hand_T_forearm()}
    transforms: dict[str, dict[int, np.ndarray]] = {}
    lengths: dict[str, dict[int, float]] = {}
    for box in boxes:
        if not box.faces:
            continue
        name = names.get(box.carrier, box.compound or box.carrier)
        offset = moved.get(box.carrier, np.eye(4))
        transforms.setdefault(name, {}).update({i: offset @ T for i, T in box.carrier_T_markers().items()})
        lengths.setdefault(name, {}).update({mid: marker_length(box.face_side(face)) for face, mid in box.faces.items()})
    compounds = {name: Compound(name, transforms[name], lengths[name]) for name in transforms}
    return MarkerMap(dictionary_name=DICTIONARY, compounds=compounds, effector="hand",
                     arm={"torso": None, "upper_arm": "upper", "forearm": "hand"})
