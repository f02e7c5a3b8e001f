"""The study engine on the paper's car: same initial states for every method, deterministic for a seed."""

import pytest
import numpy as np

from svmpc.safety.value_artifact import save_value_function
from svmpc.studies.scenario_study import ScenarioSource, StudyConfig, draw_initial_states, run_study


def _outcomes(results):
    return [(t["trial"], t["method"], t["success"], round(t["cost"], 9)) for t in results["trials"]]


def test_initial_states_are_seeded_and_safe(coarse_dubins_scenario, coarse_dubins_value):
    first = draw_initial_states(coarse_dubins_scenario, coarse_dubins_value, 20, seed=7)
    again = draw_initial_states(coarse_dubins_scenario, coarse_dubins_value, 20, seed=7)
    other = draw_initial_states(coarse_dubins_scenario, coarse_dubins_value, 20, seed=8)
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)
    assert np.all(coarse_dubins_value.values_at(first) >= 0.0)


def test_band_starts_lie_in_the_boundary_band(coarse_dubins_scenario, coarse_dubins_value):
    from svmpc.errors import ConfigError

    band = draw_initial_states(coarse_dubins_scenario, coarse_dubins_value, 50, seed=7, level=0.05, band=0.1)
    values = coarse_dubins_value.values_at(band)
    assert np.all((values >= 0.05) & (values < 0.15))
    with pytest.raises(ConfigError, match="--starts"):
        StudyConfig(starts="corners")


def test_corner_starts_lie_near_a_corner_and_in_the_set(coarse_dubins_scenario, coarse_dubins_value):
    """The sampler keeps a state only when its position is within the radius of one of the points; a map
    whose obstacles have no corner (discs) is refused in one line."""
    from svmpc.errors import ConfigError
    from svmpc.geometry.planar_shapes import Box, shape_corners
    from svmpc.safety.superlevel_sampling import sample_superlevel_set

    corners = shape_corners(Box(center=(5.0, 5.0), half_extents=(1.0, 0.5)))
    assert corners.shape == (4, 2)
    axes = tuple(coarse_dubins_scenario.system.position_axes)
    lower, upper = coarse_dubins_scenario.sampling_box()
    near = sample_superlevel_set(coarse_dubins_value, 40, 0.0, np.random.default_rng(3), lower, upper,
                                 near=(corners, axes, 0.4))
    gaps = np.hypot(near[:, axes[0], None] - corners[None, :, 0], near[:, axes[1], None] - corners[None, :, 1])
    assert np.all(gaps.min(axis=1) <= 0.4) and np.all(coarse_dubins_value.values_at(near) >= 0.0)
    planar = coarse_dubins_scenario.planar_geometry
    if planar is None or not any(len(shape_corners(s)) for s in planar.obstacles):
        with pytest.raises(ConfigError, match="corner"):
            draw_initial_states(coarse_dubins_scenario, coarse_dubins_value, 5, seed=1, corner_radius=0.25)


@pytest.mark.slow  # heavy; results in job order for any worker count: tests/unit/execution/test_execution_local.py
def test_study_is_deterministic_across_worker_counts(tmp_path, coarse_dubins_scenario, coarse_dubins_value):
    path = save_value_function(coarse_dubins_value, tmp_path / "v.npz")
    source = ScenarioSource(coarse_dubins_scenario)
    serial, _ = run_study(source, path, StudyConfig(trials=2, horizons=(10,), seed=3, workers=1),
                          progress=False, log=lambda _: None)
    parallel, outcomes = run_study(source, path, StudyConfig(trials=2, horizons=(10,), seed=3, workers=2),
                                   progress=False, log=lambda _: None)
    assert _outcomes(serial) == _outcomes(parallel)
    # Every method starts from the same states.
    starts = {o.method: [tuple(o.states[0])] for o in outcomes if o.trial == 0}
    assert starts["svmpc-10"] == starts["baseline-10"]
    assert [row["method"] for row in parallel["table"]] == ["SV-MPC (10)", "Baseline (10)"]
