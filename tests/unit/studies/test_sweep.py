"""``svmpc sweep``: the grid string, a sweep interrupted and resumed, the command end to end and its bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from svmpc.config.limits import MAX_SWEEP_CELLS
from svmpc.errors import ConfigError
from svmpc.execution import LocalExecutor, RecordSettings
from shipped_files import REPO_ROOT
from interrupted_executor import InterruptedExecutor

GUSTS = REPO_ROOT / "examples" / "dubins4d_gusts.toml"
TIMINGS = ("wall_time_s", "solve_ms")


def _tiny(folder: Path, calm: bool = False) -> Path:
    text = GUSTS.read_text().replace("shape = [31, 31, 24, 11]", "shape = [17, 17, 12, 6]")
    text = text.replace("duration = 6.0", "duration = 0.3")
    if calm:
        text = text.replace("theta = 0.5", "theta = 0.0").replace("v = 1.0", "v = 0.0")
    path = folder / ("calm.toml" if calm else "tiny.toml")
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    from svmpc.safety.scenario_value import resolve_value
    from svmpc.scenarios import load_scenario

    folder = tmp_path_factory.mktemp("sweep")
    path = _tiny(folder)
    scenario = load_scenario(path)
    _, value_path = resolve_value(scenario, None, folder / "cache", progress=False, log=lambda _: None)
    return path, scenario, value_path, folder / "cache"


def test_grid_cells_and_defaults():
    from svmpc.cli.option_values import parse_sweep_grid

    grid = parse_sweep_grid("horizon=10,20,40  disturbance=0,0.1,0.2")
    assert grid.horizons == (10, 20, 40) and grid.disturbances == (0.0, 0.1, 0.2) and grid.mismatches == (0.0,)
    cells = grid.cells()
    assert len(cells) == 9 and cells[0].to_dict() == {"horizon": 10, "disturbance": 0.0, "mismatch": 0.0,
                                                      "margin": None}
    assert parse_sweep_grid("mismatch=0,2").cells()[1].mismatch == 2.0
    assert [c.margin for c in parse_sweep_grid("horizon=10 margin=0,0.05").cells()] == [0.0, 0.05]


@pytest.mark.parametrize("text, fragment", [
    ("", "empty"), ("   ", "empty"), ("horizon", "NAME=V1"), ("=10", "NAME=V1"), ("speed=1,2", "unknown parameter"),
    ("Horizon=10", "unknown parameter"), ("horizon=10 horizon=20", "twice"), ("horizon=", "horizon"),
    ("horizon=10,,20", "empty item"), ("horizon=1", "horizon"), ("horizon=10,10", "duplicate"),
    ("horizon=1e1", "horizon"), ("disturbance=-1", "disturbance"), ("disturbance=nan", "disturbance"),
    ("disturbance=0,,1", "empty item"), ("disturbance=a", "disturbance"), ("mismatch=10", "mismatch"),
    ("mismatch=inf", "mismatch"), ("margin=2", "margin"), ("margin=nan", "margin"), ("margin=0,0", "margin"),
    ("horizon=" + ",".join(str(h) for h in range(2, 80)), "cells"),
    ("x" * 5000, "characters"),
])
def test_bad_grids_are_one_line(text, fragment):
    from svmpc.cli.option_values import parse_sweep_grid

    with pytest.raises(ConfigError) as error:
        parse_sweep_grid(text)
    assert "\n" not in str(error.value) and fragment in str(error.value) and "--grid" in str(error.value)


def test_too_many_cells_is_refused_at_the_limit():
    from svmpc.cli.option_values import parse_sweep_grid

    horizons = ",".join(str(h) for h in range(2, 2 + MAX_SWEEP_CELLS // 2))
    assert len(parse_sweep_grid(f"horizon={horizons} disturbance=0,1").cells()) == MAX_SWEEP_CELLS
    with pytest.raises(ConfigError, match="cells"):
        parse_sweep_grid(f"horizon={horizons} disturbance=0,1,2")


def _without_timings(data):
    if isinstance(data, dict):
        return {k: _without_timings(v) for k, v in data.items() if k not in TIMINGS}
    if isinstance(data, list):
        return [_without_timings(v) for v in data]
    return data


def _sweep(scenario, value_path, config, **options):
    from svmpc.studies.compare_study import grid_comparison_setup
    from svmpc.studies.scenario_study import ScenarioSource
    from svmpc.studies.scenario_sweep import run_sweep

    setup = grid_comparison_setup(ScenarioSource(scenario), str(value_path), config.bench_config())
    return run_sweep(setup, config, progress=False, log=lambda _: None, **options)


def test_an_interrupted_sweep_resumes_where_it_stopped(tiny, tmp_path):
    from svmpc.cli.option_values import parse_sweep_grid
    from svmpc.studies.scenario_sweep import SweepConfig

    _, scenario, value_path, _ = tiny
    config = SweepConfig(parse_sweep_grid("horizon=10,20 disturbance=0,1"), trials=2, seed=3, workers=1)
    record = RecordSettings(tmp_path / "jobs.jsonl")
    stopped = InterruptedExecutor(count=5)
    with pytest.raises(KeyboardInterrupt):
        _sweep(scenario, value_path, config, executor=stopped, record=record)
    lines = (tmp_path / "jobs.jsonl").read_text().splitlines()
    assert len(lines) == 1 + 5  # the header and the five finished jobs, written as they completed
    resumed_by = InterruptedExecutor()
    resumed = _sweep(scenario, value_path, config, executor=resumed_by,
                     record=RecordSettings(tmp_path / "jobs.jsonl", resume=True))
    assert resumed_by.ran == 16 - 5  # only the jobs the record did not hold
    whole = _sweep(scenario, value_path, config, executor=LocalExecutor(1))
    assert _without_timings(resumed) == _without_timings(whole)
    assert {(r["horizon"], r["disturbance"], r["controller"]) for r in whole["table"]} == {
        (h, d, c) for h in (10, 20) for d in (0.0, 1.0) for c in ("sv-mpc", "baseline")}
    other = SweepConfig(parse_sweep_grid("horizon=10,20 disturbance=0,1"), trials=2, seed=4, workers=1)
    with pytest.raises(Exception, match="another run"):  # a record of other options is not mixed in
        _sweep(scenario, value_path, other, record=RecordSettings(tmp_path / "jobs.jsonl", resume=True))


def test_margins_run_svmpc_in_every_cell_and_the_baseline_once(tiny):
    from svmpc.cli.option_values import parse_sweep_grid
    from svmpc.studies.scenario_sweep import SweepConfig

    _, scenario, value_path, _ = tiny
    config = SweepConfig(parse_sweep_grid("horizon=10 margin=0,0.3"), trials=2, seed=0, workers=1)
    results = _sweep(scenario, value_path, config)
    rows = [(r["controller"], r["margin"]) for r in results["table"]]
    assert rows == [("sv-mpc", 0.0), ("baseline", None), ("sv-mpc", 0.3)]
    assert len(results["trials"]) == 3 * 2
    default = _sweep(scenario, value_path, SweepConfig(parse_sweep_grid("horizon=10"), trials=1, workers=1))
    assert default["table"][0]["margin"] == scenario.mpc.value_margin  # the scenario's own margin, stated


def test_sweep_command_end_to_end(tiny, tmp_path, svmpc_main):
    path, _, _, cache = tiny
    status, out, err = svmpc_main(["sweep", "--scenario", str(path), "--grid", "horizon=10 disturbance=0,1",
                                         "--trials", "1", "--workers", "1", "--cache", str(cache), "--out", "out",
                                  "--no-certify"],
                                        tmp_path)
    assert status == 0, err
    results = json.loads((tmp_path / "out" / "results.json").read_text())
    assert results["grid"] == {"horizon": [10], "disturbance": [0.0, 1.0], "mismatch": [0.0], "margin": [None]}
    assert len(results["table"]) == 4 and len(results["trials"]) == 4
    assert "| horizon | B | K | margin |" in (tmp_path / "out" / "table.md").read_text()
    assert "referee: collisions / min clearance" in (tmp_path / "out" / "table.md").read_text()
    assert all(row["referee_failures"] >= row["failures"] for row in results["table"])  # l along the path, too
    assert (tmp_path / "out" / "sweep.png").stat().st_size > 10_000
    assert (tmp_path / "out" / "jobs.jsonl").exists()


@pytest.mark.parametrize("args, fragment", [
    (("--grid", "speed=1"), "unknown parameter"),
    (("--grid", "horizon=ten"), "horizon"),
    (("--grid", "horizon=" + ",".join(str(h) for h in range(2, 70))), "cells"),
    (("--grid", "horizon=10", "--cluster", "nowhere"), "--cluster"),
    (("--grid", "horizon=10", "--trials", "0"), "--trials"),
])
def test_sweep_bad_input_is_one_line(tmp_path, svmpc_main, args, fragment):
    _tiny(tmp_path)
    status, _, err = svmpc_main(["sweep", "--scenario", "tiny.toml", *args, "--out", "out"], tmp_path)
    lines = [line for line in err.splitlines() if line.strip()]
    assert status == 2 and len(lines) == 1 and fragment in lines[0], lines
    assert not (tmp_path / "out").exists() and not (tmp_path / "cache").exists()


def test_sweep_needs_a_disturbance_table_for_nonzero_bounds(tmp_path, svmpc_main):
    _tiny(tmp_path, calm=True)
    status, _, err = svmpc_main(["sweep", "--scenario", "calm.toml", "--grid", "disturbance=0,1"], tmp_path)
    assert status == 2 and "unit of --grid disturbance" in err
