"""The demonstration scene in PyBullet: HAL, a table, and marker-textured boxes, replayed and rendered.

Each marked box is one mesh body with one texture *atlas*: a tile per marker (the printed ArUco
image with its white margin) plus a plain tile in the box's colour. Each marked face maps its
central square onto its marker's tile (upright as ``face_T_marker`` lays the marker out) and the
rest of the face onto the plain tile, so one body carries distinct markers on its faces (the sim's
``add_textured_box`` repeats one texture on every face). Bodies are visual only (no collision)
and are moved kinematically to ``world_T_carrier @ carrier_T_box`` at every rendered frame.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ..fileio import atomic_write_bytes
from ..perception.compounds import face_T_marker
from ..perception.markers import generate_marker_image, get_dictionary
from ..poses import matrix_to_pose
from ..sim.assets import write_texture_png
from ..sim.world import World
from .markers import DICTIONARY, MARGIN, MarkedBox, hal_boxes, object_boxes

__all__ = ["TILE_PIXELS", "atlas_box_obj", "atlas_image", "DemoScene", "render_run"]

TILE_PIXELS = 96          # texture pixels per marker tile (black square = TILE_PIXELS / (1 + 2 MARGIN))
_FACES = ("+x", "-x", "+y", "-y", "+z", "-z")


def atlas_image(marker_ids: list[int], rgba, pixels: int = TILE_PIXELS) -> np.ndarray:
    """RGB atlas: one row of tiles, the marker tiles in ``marker_ids`` order, then one plain tile."""
    dictionary = get_dictionary(DICTIONARY)
    inner = int(round(pixels / (1.0 + 2.0 * MARGIN)))
    tiles = []
    for mid in marker_ids:
        grey = generate_marker_image(dictionary, mid, inner, MARGIN)
        tiles.append(cv2.resize(grey, (pixels, pixels), interpolation=cv2.INTER_NEAREST))
    colour = np.clip(np.asarray(rgba[:3], float) * 255.0, 0, 255).astype(np.uint8)
    rgb = [np.repeat(t[:, :, None], 3, axis=2) for t in tiles]
    rgb.append(np.broadcast_to(colour, (pixels, pixels, 3)).copy())
    return np.concatenate(rgb, axis=1)


def atlas_box_obj(box: MarkedBox) -> str:
    """OBJ text of ``box`` (its real size, centred on the box frame) with per-face atlas coordinates."""
    half = np.asarray(box.half_extents, float)
    ids = list(box.faces.values())
    n_tiles = len(ids) + 1
    # A marker face maps its tile exactly (texel edges on the face's edges), so the black square has
    # the printed size: an inset of half a texel rendered it ~1 % too large (measured, docs/perception.md).
    # Only the tile's outer white margin can meet a neighbouring tile's edge texels.

    def tile_uv(index: int):
        return index / n_tiles, (index + 1) / n_tiles

    verts, uvs, tris = [], [], []

    def quad(corners, uv_corners):
        base_v, base_t = len(verts), len(uvs)
        verts.extend(corners)
        uvs.extend(uv_corners)
        for a, b, c in ((0, 1, 2), (0, 2, 3)):
            tris.append(((base_v + a, base_t + a), (base_v + b, base_t + b), (base_v + c, base_t + c)))

    plain = ((n_tiles - 0.75) / n_tiles, (n_tiles - 0.25) / n_tiles)    # the plain tile's middle: one colour
    plain_uv = [(plain[0], 0.25), (plain[1], 0.25), (plain[1], 0.75), (plain[0], 0.75)]
    for face in _FACES:
        T = face_T_marker(face, half)
        x, y, c = T[:3, 0], T[:3, 1], T[:3, 3]
        axis = "xyz".index(face[1])
        extent_x = float(np.abs(x) @ half)       # half extents of the face along the marker's x and y
        extent_y = float(np.abs(y) @ half)

        def rect(x0, x1, y0, y1):
            return [c + x0 * x + y0 * y, c + x1 * x + y0 * y, c + x1 * x + y1 * y, c + x0 * x + y1 * y]

        if face not in box.faces:
            quad(rect(-extent_x, extent_x, -extent_y, extent_y), plain_uv)
            continue
        h = min(extent_x, extent_y)
        u0, u1 = tile_uv(ids.index(box.faces[face]))
        quad(rect(-h, h, -h, h), [(u0, 0.0), (u1, 0.0), (u1, 1.0), (u0, 1.0)])
        if extent_x > h + 1e-12:
            quad(rect(-extent_x, -h, -extent_y, extent_y), plain_uv)
            quad(rect(h, extent_x, -extent_y, extent_y), plain_uv)
        if extent_y > h + 1e-12:
            quad(rect(-h, h, -extent_y, -h), plain_uv)
            quad(rect(-h, h, h, extent_y), plain_uv)
        del axis
    lines = ["# dbnimit demonstrator marker box (texture atlas; see dbnimit/demonstrator/scene.py)"]
    lines += [f"v {v[0]:.6f} {v[1]:.6f} {v[2]:.6f}" for v in verts]
    lines += [f"vt {u:.6f} {v:.6f}" for u, v in uvs]
    lines += ["f " + " ".join(f"{vi + 1}/{ti + 1}" for vi, ti in tri) for tri in tris]
    return "\n".join(lines) + "\n"


class DemoScene:
    """A World with HAL, the task's table and marked boxes; :meth:`show` poses them, :meth:`render` draws."""

    def __init__(self, bodies: list[dict], cache: Path | None = None) -> None:
        self.world = World(robot="hal", floor=True)
        self.boxes = hal_boxes() + object_boxes(bodies)
        p = self.world.client
        for body in bodies:
            if body.get("kind") == "table":
                self.world.add_table(position=body["position"], half_extents=body["half_extents"])
        folder = self.world._cache_dir()
        self._ids: dict[str, int] = {}
        for k, box in enumerate(self.boxes):
            if box.faces:
                mesh = atomic_write_bytes(folder / f"marked_{k}.obj", atlas_box_obj(box).encode())
                png = write_texture_png(folder / f"atlas_{k}.png", atlas_image(list(box.faces.values()), box.rgba))
                visual = p.createVisualShape(p.GEOM_MESH, fileName=str(mesh), meshScale=[1.0, 1.0, 1.0])
                body_id = p.createMultiBody(baseMass=0.0, baseVisualShapeIndex=visual, baseCollisionShapeIndex=-1)
                p.changeVisualShape(body_id, -1, textureUniqueId=p.loadTexture(str(png)), rgbaColor=[1, 1, 1, 1])
            else:
                visual = p.createVisualShape(p.GEOM_BOX, halfExtents=np.asarray(box.half_extents).tolist(),
                                             rgbaColor=list(box.rgba))
                body_id = p.createMultiBody(baseMass=0.0, baseVisualShapeIndex=visual, baseCollisionShapeIndex=-1)
            self._ids[box.name] = body_id

    def close(self) -> None:
        """Close the World (and delete its generated assets)."""
        self.world.close()

    def __enter__(self) -> "DemoScene":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def show(self, q: np.ndarray, carriers: dict[str, np.ndarray]) -> None:
        """Set HAL to ``q`` and every box to ``carriers[box.carrier] @ carrier_T_box``."""
        self.world.set_joint_positions(q)
        p = self.world.client
        for box in self.boxes:
            position, quat = matrix_to_pose(carriers[box.carrier] @ box.carrier_T_box)
            p.resetBasePositionAndOrientation(self._ids[box.name], position.tolist(), quat.tolist())

    def render(self, camera) -> np.ndarray:
        """The camera's RGB image of the current state."""
        return self.world.render(camera)


def carrier_frames(run, chain, k: int) -> dict[str, np.ndarray]:
    """world_T_carrier at recording step k: HAL's links, the hand, the objects, the world."""
    links = run.realisation.link_poses[k]
    frames = {name: links[i] for i, name in enumerate(chain.link_names)}
    frames["hand"] = links[-1]
    frames.update({name: T[k] for name, T in run.realisation.world_T_objects.items()})
    frames["world"] = np.eye(4)
    return frames


def render_run(run, chain, fps: float) -> None:
    """Render ``run``'s camera frames at ``fps`` (nearest recording steps) into run.frames / run.times."""
    t = run.realisation.t
    n_frames = int(np.floor(t[-1] * fps + 1e-9)) + 1
    wanted = np.arange(n_frames) / fps
    steps = np.unique(np.clip(np.searchsorted(t, wanted - 1e-9), 0, len(t) - 1))
    frames = []
    with DemoScene(run.bodies) as scene:
        for k in steps:
            scene.show(run.realisation.q[k], carrier_frames(run, chain, k))
            frames.append(scene.render(run.camera))
    run.frames = frames
    run.times = t[steps].copy()
