"""A study's table shows a published column (the paper's Table I) only beside its shipped scenario."""

import copy

from svmpc.scenarios.shipped import load_shipped
from svmpc.studies.published_results import PUBLISHED
from svmpc.studies.published_results import published_for
from svmpc.studies.study_report import markdown_table, table_rows

PAPER_TABLE = next(table.rows for table in PUBLISHED if table.scenario == "dubins")


def _results(safety_hash: str) -> dict:
    def row(method: str, key: str, horizon: int, uses_value: bool) -> dict:
        return {"method": method, "key": key, "horizon": horizon, "uses_value_function": uses_value,
                "success_rate": 1.0, "successes": 2, "trials": 2, "higher_cost_than_reference": None,
                "jointly_successful_trials": None, "mean_cost_successful": 7.5,
                "solve_ms": {"median": 0.6, "p95": 2.1}, "fallback_steps": 0, "trials_with_rejected_plan": 0}

    return {
        "safety_hash": safety_hash,
        "scenario": {"name": "s", "task": {"duration": 2.0, "time_step": 0.01}},
        "config": {"trials": 2, "seed": 0, "reference": "SV-MPC (20)"},
        "plant": "RK4", "cost_definition": "sum",
        "table": [row("SV-MPC (20)", "svmpc-20", 20, True), row("Baseline (20)", "baseline-20", 20, False)],
    }


def test_paper_column_for_the_default_scenario():
    results = _results(load_shipped("dubins").safety_hash())
    assert published_for(results) is not None
    header, rows = table_rows(results)
    assert header[-1] == "Paper: success / higher cost" and all(len(r) == len(header) for r in rows)
    assert rows[1][-1] == f"{PAPER_TABLE['Baseline (20)'][0]} / {PAPER_TABLE['Baseline (20)'][1]}"
    assert "Paper: success / higher cost" in markdown_table(results)


def test_no_paper_column_for_another_scenario():
    default = _results(load_shipped("dubins").safety_hash())
    other = copy.deepcopy(default)
    other["safety_hash"] = "0" * 64
    assert published_for(other) is None
    assert published_for({k: v for k, v in other.items() if k != "safety_hash"}) is None
    header, rows = table_rows(other)
    assert "Paper" not in " ".join(header) and all(len(r) == len(header) == 7 for r in rows)
    table = markdown_table(other)
    assert "Paper" not in table and "100%" not in table
    # Everything but the paper column is the same.
    full_header, full_rows = table_rows(default)
    assert full_header[:-1] == header and [r[:-1] for r in full_rows] == rows


def test_the_closed_loop_scenario_bound_follows_the_referee():
    from svmpc.safety.scenario_approach import epsilon_bound

    results = _results("0" * 64)
    for row, collisions in zip(results["table"], (0, 1)):
        row.update(trials=300, referee_collisions=collisions, referee_min_margin=0.01 - collisions,
                   closed_loop_eps_bound=float(epsilon_bound(300, collisions, 1e-6)))
    table = markdown_table(results)
    # SV-MPC's row only (the baseline has no value to certify): 0 of 300 -> eps <= 2 (ln 1e6 + 1) / 300 at most
    assert "SV-MPC (20): 0 of 300 failed" in table and "Baseline (20): 1 of 300" not in table
    assert f"at most {epsilon_bound(300, 0, 1e-6):.3f}" in table and epsilon_bound(300, 0, 1e-6) < 0.1
    assert epsilon_bound(300, 1, 1e-6) > epsilon_bound(300, 0, 1e-6)
