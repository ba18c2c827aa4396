"""`dbnimit bench inference` at a tiny size: the JSON has every key the benchmark reports, and the
U-shape checks (sphere model and PyBullet) add up to ``success``."""

from __future__ import annotations

import json

import pytest

from dbnimit.cli import main

HORIZON_KEYS = ("batch_ms_median", "batch_warm_ms_median", "isam2_ms_median", "isam2_ms_p99", "replan_ms",
                "greedy_ms_per_step", "astar_ms", "batch_core_ms_median", "batch_ladder_ms_median",
                "ratio_ladder_over_batch", "ratio_astar_over_batch", "batch_nll", "astar_nll", "batch_nll_le_astar",
                "isam2_graph_error", "isam2_graph_error_reference", "isam2_max_dq_vs_reference", "replan_iterations",
                "replan_cases_ms_median", "batch_gtsam_ms_median", "batch_core_gtsam_ms_median",
                "ratio_gtsam_over_numpy", "isam2_plan_ms", "ratio_isam2_plan_over_batch", "replan_isam2_ms",
                "ratio_replan_isam2_over_batch", "replan_tail_ms", "ratio_replan_window_over_tail", "sampled_ms",
                "isam2_planning_regime_ms_median", "replan_cases_tail_ms_median")
#: every method / variant reports both success flags
FLAGGED = ("batch", "batch_core", "batch_warm", "batch_ladder", "batch_gtsam", "batch_core_gtsam", "isam2", "replan",
           "greedy", "astar", "sampled", "isam2_planning_regime")


@pytest.mark.slow
def test_bench_inference_json_keys(tmp_path):
    """One horizon (each row is the same code at another T; a second one cost a third of the test), the growth
    between two rows checked on the row and a copy of it at twice the cost (:func:`_check_growth`)."""
    out = tmp_path / "inference.json"
    assert main(["bench", "inference", "--horizons", "24", "--repeats", "1", "--ushape-steps", "20",
                 "--replan-cases", "2", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["benchmark"] == "inference"
    assert set(result["horizons"]) == {"24"}
    for T, row in result["horizons"].items():
        assert row["T"] == int(T)
        for key in HORIZON_KEYS:
            assert key in row, key
        for key in HORIZON_KEYS[:11]:
            assert row[key] > 0, (key, row[key])
        for prefix in FLAGGED:
            assert isinstance(row[f"{prefix}_collision_free"], bool) and isinstance(row[f"{prefix}_constraints_met"], bool)
        assert row["ratio_astar_over_batch"] == pytest.approx(row["astar_ms"] / row["batch_ms_median"], rel=0.05)
        assert row["ratio_ladder_over_batch"] == pytest.approx(row["batch_ladder_ms_median"] / row["batch_ms_median"],
                                                               rel=0.05)
        # iSAM2's end state is near the optimum gtsam's batch Dogleg finds on the same held graph from the straight
        # seed (iSAM2 relinearizes only past its threshold)
        assert row["isam2_graph_error"] <= row["isam2_graph_error_reference"] * 1.1 + 1e-6
        assert row["ratio_gtsam_over_numpy"] == pytest.approx(row["batch_gtsam_ms_median"] / row["batch_ms_median"],
                                                              rel=0.05)
        assert row["replan_cases"] == 2
        assert 0 <= row["replan_cases_end_collision_free"] <= 2 and 0 <= row["replan_cases_end_constraints_met"] <= 2
    assert result["growth"] == {}                           # growth needs two horizons
    _check_growth(result["horizons"]["24"])
    assert set(result["ushape"]) == {"batch", "incremental", "greedy", "astar", "sampled"}
    sampled = result["ushape"].pop("sampled")  # the planner's path itself, judged without the solver's own flags
    assert set(sampled["checks"]) == {"constraints_met", "collision_free", "pybullet_collision_free"}
    assert sampled["success"] == all(sampled["checks"].values())
    for method, r in result["ushape"].items():
        assert set(r["checks"]) == {"constraints_met", "collision_free", "within_limits", "converged", "pybullet_collision_free"}
        assert r["success"] == all(r["checks"].values())
        assert r["checks"]["pybullet_collision_free"] == (r["pybullet_colliding_samples"] == 0)
        assert r["pybullet_samples"] == 2 * 20 - 1  # slices and midpoints
        assert isinstance(r["nll"], float)


def _check_growth(row: dict) -> None:
    """``growth`` of a row and the same row at 1.5 times the horizon and twice every cost: ratios 2 and T ratio 1.5."""
    from dbnimit.bench.inference import growth

    longer = {**{k: 2 * v if isinstance(v, (int, float)) and not isinstance(v, bool) else v for k, v in row.items()},
              "T": int(1.5 * row["T"])}
    grow = growth([row, longer])
    assert (grow["from_T"], grow["to_T"]) == (row["T"], int(1.5 * row["T"])) and grow["T_ratio"] == pytest.approx(1.5)
    for key in ("batch_ms_median", "batch_ladder_ms_median", "batch_core_ms_median", "batch_gtsam_ms_median",
                "isam2_plan_ms", "isam2_ms_median", "greedy_ms_total", "astar_ms"):
        assert grow[key] == pytest.approx(2.0, abs=0.01), key
    assert growth([row]) == {}
