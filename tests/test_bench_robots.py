"""``dbnimit bench robots``: a row's counts and medians from its runs, the table line, the CLI's errors."""

from __future__ import annotations

import pytest

from dbnimit.bench import robots as br
from dbnimit.cli import main


def test_a_row_counts_every_run_and_takes_medians_over_the_runs_that_report():
    runs = [{"verdict": True, "success": True, "solve_s": 1.0, "tool_deviation_max_m": 0.002, "failure": None},
            {"verdict": True, "success": False, "solve_s": 3.0, "tool_deviation_max_m": 0.010, "failure": "collision"},
            {"verdict": False, "success": True, "solve_s": 2.0, "tool_deviation_max_m": 0.004, "failure": None},
            {"verdict": False, "success": False, "refused": "s: obstacles[0]: ...", "failure": "refused: obstacles[0]"}]
    row = br.summarise("pick_and_place", "U-shape", "xarm6", runs)
    assert (row["runs"], row["successes"], row["refused"]) == (4, 2, 1)
    assert [row[k] for k in ("verdict_true_success", "verdict_false_success", "verdict_false_failure",
                             "verdict_true_failure")] == [1, 1, 1, 1]
    assert row["solve_s_median"] == pytest.approx(2.0) and row["tool_deviation_median_m"] == pytest.approx(0.004)
    assert row["failures"] == {"collision": 1, "refused: obstacles[0]": 1}
    line = br.table_line(row)
    assert line.startswith("| pick_and_place | U-shape | xarm6 | 2/4 | 1 | 1 | 1 | 1 | 0 | 4.0 | — | — / — | 2.00 |")


def test_a_row_takes_each_executed_runs_duration_over_its_own_contexts_free_run_and_counts_contacts():
    free = [{"success": True, "verdict": True, "duration_s": 10.0, "joint_lag_max_rad": 0.01},
            {"success": True, "verdict": True, "duration_s": 20.0, "joint_lag_max_rad": 0.02},
            {"success": True, "verdict": True, "duration_s": 8.0}]
    runs = [{"success": True, "verdict": True, "duration_s": 12.0, "joint_lag_max_rad": 0.03, "collision_free": True,
             "contacts": [["left_finger", "sphere 0"]]},
            {"success": True, "verdict": True, "duration_s": 50.0, "joint_lag_max_rad": 0.09, "collision_free": False,
             "contacts": [["box", "sphere 1"]]},
            {"verdict": False, "success": False, "refused": "no room", "failure": "refused: no scene"}]
    row = br.summarise("pouring", "one sphere", "zora", runs, free)
    # 12/10 and 50/20 (the refused run has no duration); the refused context's free run pairs with nothing
    assert row["duration_ratio_median"] == pytest.approx(1.85) and row["duration_ratio_max"] == pytest.approx(2.5)
    assert row["joint_lag_max_rad"] == pytest.approx(0.09)
    assert row["contacts_on_clear_plans"] == 1        # the second plan was not called collision-free
    assert "| 0.090 | 1.85 / 2.50 |" in br.table_line(row)


@pytest.mark.parametrize("argv, option", [(["--robots", "zora,r2d2"], "--robots"), (["--contexts", "0"], "--contexts")])
def test_bench_robots_bad_options(capsys, argv, option):
    assert main(["bench", "robots", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and option in err, err
