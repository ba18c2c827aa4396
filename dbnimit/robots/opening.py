"""The closed gripper at the opening it has: the finger spheres placed where the fingers rest on a grasped object.

The sphere table's ``closed`` state covers the fingers over their whole travel (every opening at once): safe
whatever the gripper holds, but the fingers' sweep is solid, 21–30 mm looser than the open model at worst. While an
object is held the fingers rest on it, so their opening is the object's width along the closing direction. The
table's ``open`` spheres each cover one gripper link (column ``finger``); the URDF's joints from the hand link to
that link, at the profile's gripper positions, move them rigidly to any opening, so the closed model at an opening
is as tight as the open one (same spheres, same pads). The table's ``# widths:`` line (the distance between the
finger pads from open to closed, :func:`dbnimit.robots.meshfit.opening_widths`) turns an object's width into the
gripper position. A range of widths (an off-centre grasp: one finger stops before the other; a squeeze) is
covered by the spheres at its middle position, each grown by the farthest its centre moves over the range.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import RobotModelError
from .spheres import CollisionSpheres

__all__ = ["fraction_at_width", "finger_spheres", "width_range", "at_width", "at_fraction", "tool_frame", "closed_tool_spheres",
           "object_widths", "SQUEEZE"]

SQUEEZE = 0.002
"""m: how much closer than the object's width the fingers may come (contact penetration, a compliant object):
the closed model covers the fingers from the width minus this to the width."""
RANGE_SAMPLES = 9
"""Gripper positions over a width range at which the finger spheres' centres are measured (their growth)."""


def _gripper(chain) -> dict[str, tuple[float, float]]:
    from .profile import gripper_of

    gripper, _ = gripper_of(chain.name, chain.urdf_path)
    if not gripper:
        raise RobotModelError(f"{chain.urdf_path}: robot {chain.name!r} has no profiled gripper; the closed model at an "
                              "opening needs the profile's gripper joints (docs/robots.md)")
    return gripper


def fraction_at_width(spheres: CollisionSpheres, width: float) -> float:
    """The gripper position (0 open ... 1 closed) at which the fingers are ``width`` (m) apart, from the table's
    widths (interpolated; 0 for a width the open gripper does not reach, 1 below the closed one's)."""
    if len(spheres.widths) < 2:
        raise RobotModelError(f"{spheres.source}: no '# widths:' line; refit the table with python -m "
                              "dbnimit.robots.meshfit to place the fingers at an opening")
    widths = np.minimum.accumulate(np.asarray(spheres.widths, float))   # non-increasing from open to closed
    fractions = np.linspace(0.0, 1.0, len(widths))
    return float(np.interp(float(width), widths[::-1], fractions[::-1]))


@lru_cache(maxsize=16)
def _joints(urdf: str):
    from .urdf import parse_urdf

    return parse_urdf(Path(urdf))


def _motion(joint, value: float) -> np.ndarray:
    T = np.eye(4)
    if joint.type == "prismatic":
        T[:3, 3] = joint.axis * value
    elif joint.type in ("revolute", "continuous"):
        T[:3, :3] = Rotation.from_rotvec(joint.axis * value).as_matrix()
    return joint.parent_T_joint @ T


def _link_T_finger(chain, link: str, finger: str, gripper: dict[str, tuple[float, float]], s: float) -> np.ndarray:
    """Pose (4, 4) of gripper link ``finger`` in chain link ``link``'s frame at gripper position ``s``."""
    model = _joints(str(chain.urdf_path))
    path = model.path_to(finger)
    names = [j.parent for j in path]
    if link not in names:
        raise RobotModelError(f"{chain.urdf_path}: gripper link {finger!r} does not hang off chain link {link!r}")
    T = np.eye(4)
    for joint in path[names.index(link):]:
        opened, closed = gripper.get(joint.name, (0.0, 0.0))
        T = T @ _motion(joint, opened + s * (closed - opened))
    return T


def finger_spheres(chain, spheres: CollisionSpheres, low: float, high: float | None = None) -> CollisionSpheres:
    """The ``open`` finger spheres of ``spheres`` moved with their gripper links to cover the fingers at every gripper
    position in [``low``, ``high``] (fractions, 0 open ... 1 closed; ``high`` None: the one position ``low``),
    state ``closed`` (the module docstring)."""
    high = low if high is None else high
    low, high = sorted((float(np.clip(low, 0.0, 1.0)), float(np.clip(high, 0.0, 1.0))))
    keep = [i for i, (state, finger) in enumerate(zip(spheres.states, spheres.fingers)) if state == "open" and finger]
    if not keep:
        raise RobotModelError(f"{spheres.source}: no open sphere names its gripper link (column finger); refit the "
                              "table with python -m dbnimit.robots.meshfit")
    gripper = _gripper(chain)
    out = spheres.subset(keep)
    positions = np.linspace(low, high, RANGE_SAMPLES) if high > low else np.array([low])
    middle = 0.5 * (low + high)
    centres, radii = out.centers.copy(), out.radii.copy()
    for pair in sorted(set(zip(out.links, out.fingers))):
        rows = [k for k, key in enumerate(zip(out.links, out.fingers)) if key == pair]
        inverse_open = np.linalg.inv(_link_T_finger(chain, *pair, gripper, 0.0))
        at_open = np.c_[out.centers[rows], np.ones(len(rows))].T

        def moved(s: float) -> np.ndarray:
            return (_link_T_finger(chain, *pair, gripper, s) @ inverse_open @ at_open)[:3].T

        centres[rows] = moved(middle)
        reach = np.max([np.linalg.norm(moved(float(s)) - centres[rows], axis=1) for s in positions], axis=0)
        radii[rows] = out.radii[rows] + reach
    return CollisionSpheres(out.links, centres, radii, out.paddings + (radii - out.radii), spheres.padding, out.source,
                            ("closed",) * len(keep), out.fingers, spheres.widths)


def width_range(spheres: CollisionSpheres, narrow: float, wide: float | None = None,
                squeeze: float = SQUEEZE) -> tuple[float, float]:
    """The gripper positions (fractions) of the fingers resting on an object ``narrow`` ... ``wide`` (m) across
    (``wide`` None: ``narrow``), ``squeeze`` closer at most."""
    wide = narrow if wide is None else wide
    return fraction_at_width(spheres, max(wide, narrow)), fraction_at_width(spheres, max(min(wide, narrow) - squeeze, 0.0))


def at_width(chain, narrow: float, wide: float | None = None, squeeze: float = SQUEEZE) -> CollisionSpheres:
    """``chain``'s sphere table with its ``closed`` state (the sweep over the whole travel) replaced by the finger
    spheres at the opening of a held object ``narrow`` ... ``wide`` (m) across (:func:`width_range`)."""
    return at_fraction(chain, *width_range(chain.collision_spheres, narrow, wide, squeeze))


def at_fraction(chain, low: float, high: float | None = None) -> CollisionSpheres:
    """``chain``'s sphere table with its ``closed`` state replaced by the finger spheres covering the gripper
    positions [``low``, ``high``] (fractions 0 open ... 1 closed, :func:`finger_spheres`)."""
    spheres = chain.collision_spheres
    fingers = finger_spheres(chain, spheres, low, high)
    rest = spheres.subset([i for i, state in enumerate(spheres.states) if state != "closed"])
    return CollisionSpheres(rest.links + fingers.links, np.vstack([rest.centers, fingers.centers]),
                            np.concatenate([rest.radii, fingers.radii]), np.concatenate([rest.paddings, fingers.paddings]),
                            max(spheres.padding, float(fingers.paddings.max(initial=0.0))), spheres.source,
                            rest.states + fingers.states, rest.fingers + fingers.fingers, spheres.widths)


def tool_frame(chain, link: str) -> np.ndarray:
    """tool_T_link (4, 4): chain link ``link`` in the tip (tool) frame; the link must be rigid with the tip (no
    actuated joint between them: the hand that carries the fingers)."""
    anchor, tip = chain._anchors.get(link), chain._anchors[chain.tip_link]
    if anchor is None or anchor.joints != tip.joints:
        raise RobotModelError(f"{chain.urdf_path}: link {link!r} does not move with the tool {chain.tip_link!r}")
    return np.linalg.inv(tip.frame_T_link) @ anchor.frame_T_link


def closed_tool_spheres(chain, narrow: float, wide: float | None = None,
                        squeeze: float = SQUEEZE) -> tuple[np.ndarray, np.ndarray]:
    """Centres (P, 3) in the tool frame and radii (P,) of the finger spheres resting on a held object ``narrow`` ...
    ``wide`` (m) across (:func:`finger_spheres`): they ride on the tool like a carried object's (the planner's
    :func:`dbnimit.inference.carried.with_carried`)."""
    spheres = chain.collision_spheres
    fingers = finger_spheres(chain, spheres, *width_range(spheres, narrow, wide, squeeze))
    local = np.empty((len(fingers), 3))
    for link in set(fingers.links):
        rows = [k for k, l in enumerate(fingers.links) if l == link]
        T = tool_frame(chain, link)
        local[rows] = fingers.centers[rows] @ T[:3, :3].T + T[:3, 3]
    return local, fingers.radii.copy()


def object_widths(tool_points: np.ndarray) -> tuple[float, float]:
    """The opening (narrow, wide) on an object given as points in the tool frame (x the closing direction, the
    fingers symmetric about x = 0): from twice its nearer side to twice its farther side (the fingers rest on both
    sides whether it sits centred or not)."""
    x = np.asarray(tool_points, float).reshape(-1, 3)[:, 0]
    sides = np.array([max(-x.min(), 0.0), max(x.max(), 0.0)])
    return 2.0 * float(sides.min()), 2.0 * float(sides.max())
