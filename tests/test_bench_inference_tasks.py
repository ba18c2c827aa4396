"""``dbnimit bench inference --tasks`` at a tiny size (JSON keys, rates consistent with the items, --compare
applied), its CLI errors, and the drawing of the spheres on the path (clear of objects and start, seeded)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dbnimit.bench import inference_tasks as it
from dbnimit.cli import main
from dbnimit.execution import sample_contexts
from dbnimit.execution.contexts import zora_home_q
from dbnimit.geometry import distances
from dbnimit.inference.kinematics import ChainKinematics
from dbnimit import robots

RECORD_KEYS = ("task", "variant", "contexts", "solve_ms_median", "solve_ms_p95", "iterations_median",
               "collision_free_rate", "constraints_met_rate", "success_rate", "ratio_to_free")


@pytest.mark.slow
def test_bench_inference_tasks_tiny(tmp_path):
    out = tmp_path / "tasks.json"
    assert main(["bench", "inference", "--tasks", "pick_and_place", "--contexts", "1", "--variants", "free,one-sphere",
                 "--compare", "cap:max_iterations=2", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    records = {(r["settings"], r["variant"]): r for r in result["results"]}
    assert set(records) == {(s, v) for s in ("default", "cap") for v in ("free", "one-sphere")}
    for r in records.values():
        for key in RECORD_KEYS:
            assert key in r, key
        items = r["items"]
        assert r["task"] == "pick_and_place" and r["contexts"] == len(items) == 1
        for flag in ("collision_free", "constraints_met", "success"):
            assert r[f"{flag}_rate"] == pytest.approx(np.mean([i[flag] for i in items]))
        assert r["solve_ms_median"] == pytest.approx(np.median([i["solve_ms"] for i in items]), abs=1e-3)
        assert r["solve_ms_p95"] >= r["solve_ms_median"] > 0
        assert r["iterations_median"] == np.median([i["iterations"] for i in items])
        free = records[(r["settings"], "free")]["solve_ms_median"]
        assert r["ratio_to_free"] == pytest.approx(r["solve_ms_median"] / free, rel=1e-3, abs=1e-3)
        for i in items:  # a failed plan names its worst violation
            assert (i["worst_violation"] is None) == i["constraints_met"]
            assert i["constraints_met"] or isinstance(i["worst_violation"], str) and i["worst_violation"]
    # the compared settings reached the solver (LM capped at 2 iterations per solve from the fused seed)
    assert records[("cap", "free")]["iterations_median"] < records[("default", "free")]["iterations_median"]
    assert "ratio_to_default" in records[("cap", "free")]
    # the sphere variant carries one sphere, the same under both settings, clear of the objects
    context = sample_contexts("pick_and_place", 1, seed=100)[0]
    spheres = [records[(s, "one-sphere")]["items"][0]["obstacles"] for s in ("default", "cap")]
    assert spheres[0] == spheres[1] and len(spheres[0]) == 1
    centre, radius = np.array(spheres[0][0]["sphere"]), spheres[0][0]["radius"]
    assert np.min(distances(it.keep_out(context), centre[None, :])[0]) >= radius + it.OBJECT_CLEARANCE - 1e-3
    lin = result["linearize"]["pick_and_place"]
    assert lin["T"] == 100 and lin["free_ms_median"] > 0 and lin["one_sphere_ms_median"] > 0
    assert lin["ratio_free_to_column"] == pytest.approx(lin["free_ms_median"] / lin["column_ms_median"], rel=0.01)


@pytest.mark.parametrize("argv, option", [
    (["--tasks", "--variants", "free,cube"], "--variants"),
    (["--tasks", "--compare", "nocolon"], "--compare"),
    (["--tasks", "--compare", "x:no_such_field=1"], "--compare x"),
    (["--tasks", "--compare", "x:max_iterations=-1"], "--compare x"),
    (["--tasks", "juggling"], "--tasks"),
    (["--tasks", "--contexts", "0"], "--contexts"),
])
def test_bench_inference_tasks_bad_options(capsys, argv, option):
    assert main(["bench", "inference", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and option in err, err


def test_compare_values_are_yaml_and_lists_stay_whole():
    (name, overrides), = it.parse_compare(["new:seeds=single,constraint_repair=false,factors=[observation, motion]"])
    assert name == "new" and overrides == {"seeds": "single", "constraint_repair": False,
                                           "factors": ["observation", "motion"]}


def _waypoint_path(context, start_tip: np.ndarray, L: int = 100) -> np.ndarray:
    """An effector path (L, 3) from the start's tip through every keep-out body, back to the tip between them:
    the middle of the horizon runs through the objects and the start's tip, so draws there must be rejected."""
    points = [start_tip]
    for b in it.keep_out(context):
        points += [np.asarray(b.center, float), start_tip]
    s = np.linspace(0.0, len(points) - 1, L)
    k = np.minimum(s.astype(int), len(points) - 2)
    a = (s - k)[:, None]
    return (1 - a) * np.array(points)[k] + a * np.array(points)[k + 1]


@pytest.mark.parametrize("task", ["pick_and_place", "pouring", "whiteboard"])
def test_draw_spheres_clear_of_objects_and_start_and_seeded(task):
    kin = ChainKinematics(robots.load("zora"))
    start = zora_home_q(task)
    centers, radii = kin.centers(start[None, :])[0], kin.sphere_radii
    tip = kin.evaluate(start[None, :]).p[0]
    margin = 0.04
    rejected_somewhere = False
    for k, context in enumerate(sample_contexts(task, 4, seed=7)):
        bodies = it.keep_out(context)
        path = _waypoint_path(context, tip)
        for seed in range(5):
            spheres = it.draw_spheres(path, bodies, centers, radii, margin, 2, np.random.default_rng([k, seed]))
            again = it.draw_spheres(path, bodies, centers, radii, margin, 2, np.random.default_rng([k, seed]))
            assert [(tuple(s.center), s.radius) for s in spheres] == [(tuple(s.center), s.radius) for s in again]
            for s in spheres:
                assert it.SPHERE_RADIUS[0] <= s.radius <= it.SPHERE_RADIUS[1]
                assert np.min(distances(bodies, s.center[None, :])[0]) >= s.radius + it.OBJECT_CLEARANCE
                assert np.min(np.linalg.norm(centers - s.center, axis=1) - radii - s.radius) >= margin
                lo, hi = int(np.ceil(0.2 * 99)), int(np.floor(0.8 * 99))
                gap = np.min(np.linalg.norm(path[lo:hi + 1] - s.center, axis=1))
                assert gap <= it.SPHERE_OFFSET[1] + 1e-9   # on the path's middle 60 %
            # the same seed without any keep-out: does the first draw break a rule the real draw kept?
            free = it.draw_spheres(path, [], centers[:0], radii[:0], margin, 2, np.random.default_rng([k, seed]))
            rejected_somewhere |= any(np.min(distances(bodies, s.center[None, :])[0]) < s.radius + it.OBJECT_CLEARANCE
                                      or np.min(np.linalg.norm(centers - s.center, axis=1) - radii - s.radius) < margin
                                      for s in free)
    assert rejected_somewhere
