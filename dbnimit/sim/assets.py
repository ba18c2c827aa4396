"""Generated simulation assets: a unit box mesh whose every face carries the whole texture.

PyBullet's primitive box maps a texture onto only part of each face, so a printed ArUco marker
would be cut off; this OBJ gives every face the full [0, 1]² texture square instead.
Looking at a face from outside, the texture image appears upright and unmirrored with image "up"
along: +y on the top face (+z), -y on the bottom face (-z), and +z on the four side faces.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ..errors import ConfigError
from ..fileio import atomic_write_bytes

__all__ = ["BOX_FACE_UP", "textured_box_obj", "write_texture_png"]

# outward normal -> image "up" direction on that face (viewed from outside)
BOX_FACE_UP: dict[tuple[int, int, int], tuple[int, int, int]] = {
    (0, 0, 1): (0, 1, 0),
    (0, 0, -1): (0, -1, 0),
    (1, 0, 0): (0, 0, 1),
    (-1, 0, 0): (0, 0, 1),
    (0, 1, 0): (0, 0, 1),
    (0, -1, 0): (0, 0, 1),
}


def textured_box_obj() -> str:
    """Wavefront OBJ text of the unit cube [-0.5, 0.5]³ with per-face texture coordinates and normals."""
    lines = ["# dbnimit unit box: every face maps the full texture (see dbnimit/sim/assets.py)"]
    faces = []
    for index, (normal, up) in enumerate(BOX_FACE_UP.items()):
        nrm, upv = np.array(normal, float), np.array(up, float)
        right = np.cross(-nrm, upv)  # viewer looks along -normal with 'up' up
        centre = 0.5 * nrm
        # bottom-left, bottom-right, top-right, top-left: counter-clockwise seen from outside
        for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            x, y, z = centre + 0.5 * du * right + 0.5 * dv * upv
            lines.append(f"v {x:g} {y:g} {z:g}")
        lines.append(f"vn {nrm[0]:g} {nrm[1]:g} {nrm[2]:g}")
        base = 4 * index
        faces.append([(base + k + 1, k + 1, index + 1) for k in range(4)])
    lines += ["vt 0 0", "vt 1 0", "vt 1 1", "vt 0 1"]
    for quad in faces:
        for tri in ((0, 1, 2), (0, 2, 3)):
            lines.append("f " + " ".join(f"{quad[k][0]}/{quad[k][1]}/{quad[k][2]}" for k in tri))
    return "\n".join(lines) + "\n"


def write_texture_png(path: str | Path, image_rgb: np.ndarray) -> Path:
    """Write an (H, W, 3) uint8 RGB (or (H, W) grey) image as PNG, atomically, for ``loadTexture``."""
    image = np.asarray(image_rgb)
    if image.ndim == 2:
        image = np.repeat(image[:, :, None], 3, axis=2)
    if image.ndim != 3 or image.shape[2] != 3 or image.shape[0] < 1 or image.shape[1] < 1:
        raise ConfigError(f"texture_rgb_image: expected an (H, W, 3) RGB or (H, W) grey image, got shape {image.shape}")
    if image.dtype != np.uint8:
        if np.issubdtype(image.dtype, np.floating) and image.size and image.min() >= 0 and image.max() <= 1:
            image = np.round(image * 255.0)
        image = np.clip(image, 0, 255).astype(np.uint8)
    ok, encoded = cv2.imencode(".png", np.ascontiguousarray(image[:, :, ::-1]))
    if not ok:
        raise ConfigError("texture_rgb_image: OpenCV could not encode the image as PNG")
    return atomic_write_bytes(path, encoded.tobytes())
