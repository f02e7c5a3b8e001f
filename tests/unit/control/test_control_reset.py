"""A reset controller behaves exactly like a fresh one (no solver state leaks between rollouts)."""

import numpy as np

from svmpc.simulation.closed_loop import run_closed_loop
from svmpc.simulation.system_plant import scenario_plant
from svmpc.studies.scenario_study import Method, build_controller, draw_initial_states


def test_reused_controller_matches_fresh_controller(coarse_dubins_scenario, coarse_dubins_value):
    scenario, vf = coarse_dubins_scenario, coarse_dubins_value
    plant = scenario_plant(scenario)
    starts = draw_initial_states(scenario, vf, 4, seed=11)
    for method in (Method(False, 20), Method(True, 20)):
        reused = build_controller(scenario, method, vf)
        for x0 in starts:
            with_history = run_closed_loop(reused, plant, x0, 60)
            fresh = run_closed_loop(build_controller(scenario, method, vf), plant, x0, 60)
            np.testing.assert_array_equal(with_history.states, fresh.states)
            assert [r.source for r in with_history.records] == [r.source for r in fresh.records]
