"""``grasped: OBJECT``: the gripper closed on the object and held it (every grasp attempt attached it)."""

from __future__ import annotations

from ._common import Verdict, body_name, params

NAME = "grasped"
DESCRIPTION = "the gripper grasped the object (at least one grasp of it, and every grasp attempt attached its object)"


def parse(source, value, key, names, bodies) -> dict:
    p = params(source, value, key, ("object",), ("object",), shorthand="object")
    body_name(source, p["object"], f"{key}.object", bodies)
    return p


def measure(ex, p) -> Verdict:
    tries = [e for e in ex.events if e["action"] == "grasp"]
    ok = any(e["object"] == p["object"] for e in tries) and all(e["ok"] for e in tries)
    return Verdict(bool(ok), {"grasped": bool(ok)}, [] if ok else [f"grasp of {p['object']}"])
