"""From the demonstrator's hand to the robot's tool: the tool point and tool axes per task.

The demonstrations record HAL's hand frame (``hand_tcp``, docs/robots.md); the robot reproduces with
its tool frame: Zora's gripper tip (``gripper_tcp``: z = approach axis, fingers closing along x), and
every robot profile's ``tool`` follows the same convention (docs/robots.md, "Robot profiles"), so one
retargeted demonstration serves every robot. What a relation
must carry over is the *tool's* pose relative to the objects, so each demonstration's effector is
re-expressed, before learning, as the pose of a tool rigidly attached to the hand (a constant
``hand_T_tool`` per task, from the demonstrator's geometry in :mod:`dbnimit.demonstrator`):

- pick-and-place: the box hangs ``GRASP_OFFSET`` below the palm along the hand axis that stays
  vertical; Zora's tip holds it :data:`~dbnimit.execution.synthetic.GRASP_HEIGHT` above its
  centre, pointing down (tool z = −hand axis), fingers closing along the hand's y;
- pouring: the tip sits on the bottle's axis 2 cm above its middle (where the palm grasps it),
  approaching from the palm side (tool z = −hand z) with the bottle's axis along tool y;
- whiteboard: the tool point is the sponge's face (``CONTACT_OFFSET`` along the sponge normal),
  the tool z the normal into the board.

Demonstrations not made by the demonstrator (``metadata["source"]``) are left unchanged. The
whiteboard's corners are added as objects from the board frame and the size in the metadata.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ..demonstration import Demonstration, Trajectory
from ..errors import DataError
from .contexts import CORNERS, corner_positions
from .synthetic import GRASP_HEIGHT

__all__ = ["hand_T_tool", "retarget", "from_demonstrator", "add_board_corners"]


def _frame(z: np.ndarray, y_hint: np.ndarray) -> np.ndarray:
    """Rotation matrix (columns x, y, z) with z along ``z`` and y as close to ``y_hint`` as possible."""
    z = np.asarray(z, float) / np.linalg.norm(z)
    y = np.asarray(y_hint, float) - np.dot(y_hint, z) * z
    y /= np.linalg.norm(y)
    return np.column_stack([np.cross(y, z), y, z])


def hand_T_tool(task: str) -> np.ndarray:
    """The tool's pose (4, 4) in the demonstrator's hand frame for ``task`` (see the module docstring)."""
    T = np.eye(4)
    if task == "pick_and_place":
        from ..demonstrator import pick_and_place as m

        axis = m.HAND_AXIS / np.linalg.norm(m.HAND_AXIS)
        T[:3, :3] = _frame(-axis, np.cross(-axis, [0.0, 1.0, 0.0]))  # fingers (tool x) along the hand's y
        T[:3, 3] = -(m.GRASP_OFFSET - GRASP_HEIGHT) * axis
    elif task == "pouring":
        from ..demonstrator import pouring as m

        axis = m.HAND_AXIS / np.linalg.norm(m.HAND_AXIS)
        T[:3, :3] = _frame([0.0, 0.0, -1.0], axis)
        T[:3, 3] = m.HAND_P_BOTTLE + 0.02 * axis
    elif task == "whiteboard":
        from ..demonstrator import whiteboard as m

        axis = m.HAND_AXIS / np.linalg.norm(m.HAND_AXIS)
        T[:3, :3] = _frame(axis, [0.0, 1.0, 0.0])
        T[:3, 3] = m.CONTACT_OFFSET * axis
    else:
        raise DataError(f"hand_T_tool: task: expected pick_and_place, pouring or whiteboard, got {task!r}")
    return T


def from_demonstrator(demo: Demonstration) -> bool:
    """True when ``demo`` was made by :mod:`dbnimit.demonstrator` (its effector is HAL's hand)."""
    return str(demo.metadata.get("source", "")).startswith("dbnimit.demonstrator")


def add_board_corners(demo: Demonstration, size: tuple[float, float] | None = None) -> Demonstration:
    """``demo`` with the board's four corners (corner_ul, _ur, _lr, _ll) as objects, each carrying the
    board's orientation; ``size`` (width, height) defaults to ``metadata["context"]["board_size"]``."""
    if all(name in demo.objects for name in CORNERS):
        return demo
    if "board" not in demo.objects:
        raise DataError(f"{demo.name}: objects: expected 'board' (or the corners {', '.join(CORNERS)})")
    if size is None:
        context = demo.metadata.get("context") or {}
        size = context.get("board_size") or demo.metadata.get("board_size")
    if size is None:
        raise DataError(f"{demo.name}: metadata.context.board_size: expected the board's (width, height) in m")
    board = demo.objects["board"]
    if board.orientation is None:
        raise DataError(f"{demo.name}: objects.board.orientation: expected the board frame's orientation")
    objects = dict(demo.objects)
    rot = Rotation.from_quat(board.orientation)
    w, h = float(size[0]), float(size[1])
    for k, name in enumerate(CORNERS):
        local = [[0.0, 0.0, 0.0], [w, 0.0, 0.0], [w, h, 0.0], [0.0, h, 0.0]][k]
        objects[name] = Trajectory(position=board.position + rot.apply(local), orientation=board.orientation)
    return _with(demo, demo.effector, objects)


def _with(demo: Demonstration, effector: Trajectory, objects, **metadata) -> Demonstration:
    return Demonstration(t=demo.t, effector=effector, objects=objects, joints=demo.joints, grasp=demo.grasp,
                         name=demo.name, metadata={**demo.metadata, **metadata})


def retarget(demo: Demonstration, task: str) -> Demonstration:
    """``demo`` with its effector re-expressed as Zora's tool (:func:`hand_T_tool`) when it comes from
    the demonstrator, and with the board corners added for the whiteboard."""
    out = demo
    if from_demonstrator(demo):
        if demo.effector.orientation is None:
            raise DataError(f"{demo.name}: effector.orientation: expected the hand's orientation to retarget it")
        T = hand_T_tool(task)
        R_hand = Rotation.from_quat(demo.effector.orientation)
        position = demo.effector.position + R_hand.apply(T[:3, 3])
        orientation = (R_hand * Rotation.from_matrix(T[:3, :3])).as_quat()
        out = _with(demo, Trajectory(position=position, orientation=orientation), demo.objects,
                    retargeted={"hand_T_tool": T.round(6).tolist()})
    if task == "whiteboard":
        out = add_board_corners(out)
    return out
