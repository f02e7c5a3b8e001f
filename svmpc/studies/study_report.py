"""A study's table (the paper's layout plus svmpc's own columns) and its output files."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from svmpc.atomic_files import write_json_atomic, write_text_atomic

def _percent(value: float | None) -> str:
    return "-" if value is None or value != value else f"{100 * value:.1f}%"


def table_rows(results: dict[str, Any]) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the table as strings.

    The last column, the published numbers, is there only for a shipped scenario that has them.
    """
    from svmpc.studies.published_results import published_for

    reference = results["config"]["reference"]
    published = published_for(results)
    paper_column = published is not None
    refereed = any(row.get("referee_collisions") is not None for row in results["table"])
    mover = any("reached" in row for row in results["table"])
    header = [
        "Method", "Rollout success rate", f"% trajectories with higher cost than {reference}",
        "Mean cost (m s, successful)", "Solve ms median / p95", "Fallback steps",
        "Trials with a rejected plan",
    ] + (["Referee: collisions / min clearance"] if refereed else []) + (
        ["Reach, time to goal median / max (s)", "One-period overrides"] if mover else []) + (
        ["Paper: success / higher cost"] if paper_column else [])
    rows = []
    for row in results["table"]:
        share = row["higher_cost_than_reference"]
        joint = row["jointly_successful_trials"]
        cells = [
            row["method"],
            f"{_percent(row['success_rate'])} ({row['successes']}/{row['trials']})",
            "-" if share is None else f"{_percent(share)} (of {joint})",
            "-" if row["mean_cost_successful"] is None else f"{row['mean_cost_successful']:.3f}",
            f"{row['solve_ms']['median']:.2f} / {row['solve_ms']['p95']:.2f}",
            str(row["fallback_steps"]),
            str(row["trials_with_rejected_plan"]),
        ]
        if refereed:
            clearance = row.get("referee_min_margin")
            cells.append("-" if clearance is None else f"{row['referee_collisions']} / {clearance:+.4f}")
        if mover:
            median, largest = row["time_to_goal_median"], row["time_to_goal_max"]
            cells.append(f"{row['reached']}/{row['trials']}" + ("" if median is None else
                                                                 f", {median:.2f} / {largest:.2f}"))
            cells.append(str(row["one_step_overrides"]))
        if paper_column:
            paper = published.rows.get(row["method"], ("?", "?"))
            cells.append(f"{paper[0]} / {paper[1]}")
        rows.append(cells)
    return header, rows


def _title(study: str) -> str:
    return "Study" if study == "study" else f"{study.capitalize()} study"


def markdown_table(results: dict[str, Any]) -> str:
    """The table in Markdown, with a caption saying what was measured."""
    header, rows = table_rows(results)
    config = results["config"]
    lines = [
        f"{_title(results.get('study', 'study'))}: {config['trials']} initial states drawn from "
        f"{results.get('initial_states_from', '{V >= 0}')} (seed {config['seed']}), "
        f"task horizon {results['scenario']['task']['duration']} s, dt {results['scenario']['task']['time_step']} s, "
        f"scenario '{results['scenario']['name']}'. Plant: {results['plant']}. "
        f"Cost: {results['cost_definition']}." + (
            f" Referee: {results['referee']}; success counts the samples, the referee the path."
            if results.get("referee") else ""),
        "",
        "| " + " | ".join(header) + " |",
        "|" + "|".join("---" for _ in header) + "|",
    ]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    bounds = [row for row in results["table"] if row.get("closed_loop_eps_bound") is not None
              and row.get("uses_value_function")]
    if bounds:
        beta = results.get("closed_loop_beta", 1e-6)
        lines += ["", "Closed loop by the scenario approach (the trials' starts are uniform in the set named above, "
                  "the referee judges each): " + "; ".join(
                      f"{row['method']}: {row['referee_collisions']} of {row['trials']} failed, so a start drawn "
                      f"the same way fails with probability at most {row['closed_loop_eps_bound']:.3f}"
                      for row in bounds) + f" (confidence 1 - {beta:g} each)."]
    return "\n".join(lines) + "\n"


def write_results(results: dict[str, Any], out_dir: Path) -> tuple[Path, Path]:
    """``results.json`` and ``table.md`` (:func:`markdown_table`) in ``out_dir``."""
    return write_results_and_table(out_dir, results, markdown_table(results))


def write_results_and_table(out_dir: Path, results: dict[str, Any], table: str) -> tuple[Path, Path]:
    """``results.json`` (``results``) and ``table.md`` (``table``) in ``out_dir``, each written atomically."""
    out_dir.mkdir(parents=True, exist_ok=True)
    json_path, table_path = out_dir / "results.json", out_dir / "table.md"
    write_json_atomic(json_path, results)
    write_text_atomic(table_path, table)
    return json_path, table_path
