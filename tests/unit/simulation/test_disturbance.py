"""Bounded rate disturbances: the scenario table, the disturbed plant, the robust certificate and study."""

from __future__ import annotations

import json

import numpy as np
import pytest

from svmpc.errors import ConfigError
from svmpc.scenarios.scenario_file import load_scenario, parse_scenario
from svmpc.simulation.disturbance_models import DisturbanceDraw
from svmpc.simulation.system_plant import scenario_plant
from svmpc.systems.control_affine import ControlAffineSystem
from svmpc.systems.rate_disturbance import RateDisturbance, disturbance_from_bounds
from shipped_files import REPO_ROOT, tiny_gusts_text
from cli_runner import svmpc_in_process

GUSTS = REPO_ROOT / "examples" / "dubins4d_gusts.toml"



def _tomllib_parse(text: str) -> dict:
    import tomllib

    return tomllib.loads(text)


def test_table_resolves_axis_names_and_enters_the_safety_hash():
    scenario = parse_scenario(_tomllib_parse(tiny_gusts_text()), source="gusts.toml")
    assert scenario.robust and scenario.disturbance.axes == (2, 3)
    assert scenario.disturbance_description() == {"theta": 0.5, "v": 1.0}
    nominal = scenario.nominal()
    assert not nominal.robust and nominal.safety_hash() != scenario.safety_hash()
    assert "disturbance" not in nominal.safety_dict()  # scenarios without one keep their old hash
    zero = parse_scenario(_tomllib_parse(tiny_gusts_text(**{"theta = 0.5": "theta = 0.0", "v = 1.0": "v = 0.0"})))
    assert not zero.robust and zero.safety_hash() == nominal.safety_hash()


@pytest.mark.parametrize("old, new, fragment", [
    ("theta = 0.5", "omega = 0.5", "omega"),
    ("theta = 0.5", "theta = -0.5", ">= 0"),
    ("theta = 0.5", 'theta = "big"', "number"),
    ("theta = 0.5", "theta = inf", "finite"),
])
def test_bad_tables_are_config_errors(old, new, fragment):
    with pytest.raises(ConfigError, match=fragment):
        parse_scenario(_tomllib_parse(tiny_gusts_text(**{old: new})))


def test_rate_disturbance_rules():
    d = disturbance_from_bounds({"v": 1.0, "theta": 0.5}, ("px", "py", "theta", "v"), "where")
    assert d.axes == (2, 3) and d.bounds == (0.5, 1.0)
    np.testing.assert_array_equal(d.worst_case(np.array([1.0, -1.0, 2.0, -3.0])), [0.0, 0.0, -0.5, 1.0])
    np.testing.assert_array_equal(d.scaled(2.0).bound_vector, [0.0, 0.0, 1.0, 2.0])
    with pytest.raises(ConfigError):
        d.scaled(-1.0)
    with pytest.raises(ConfigError):
        RateDisturbance((0, 0), (1.0, 1.0), 2)


class _Integrator(ControlAffineSystem):
    """x' = u on one axis, |u| <= 1: the disturbed RK4 step has a closed form."""

    state_dim, control_dim = 1, 1
    control_lower, control_upper = np.array([-1.0]), np.array([1.0])

    def drift(self, state, xp=np):
        return xp.zeros_like(state)

    def control_matrix(self, state, xp=np):
        return xp.ones(state.shape + (1,))


def test_rk4_adds_the_disturbance_to_every_rate():
    x = _Integrator().rk4_step(np.array([0.0]), np.array([0.5]), 0.1, 4, disturbance=np.array([0.25]))
    assert x[0] == pytest.approx(0.1 * 0.75)


def test_jax_system_rk4_matches_the_numpy_reference_with_a_disturbance():
    scenario = load_scenario(GUSTS)
    system = scenario.system
    rng = np.random.default_rng(0)
    x = rng.uniform(system.state_lower, system.state_upper, size=(5, 4))
    u = rng.uniform(system.control_lower, system.control_upper, size=(5, 2))
    d = rng.uniform(-1, 1, size=(5, 4))
    fast = system.rk4_step(x, u, 0.01, 4, d)
    reference = ControlAffineSystem.rk4_step(system, x, u, 0.01, 4, d)
    np.testing.assert_allclose(fast, reference, atol=1e-12)
    np.testing.assert_allclose(system.rk4_step(x, u, 0.01, 4), ControlAffineSystem.rk4_step(system, x, u, 0.01, 4),
                               atol=1e-12)


def test_plant_draws_are_seeded_and_the_same_for_every_controller():
    scenario = load_scenario(GUSTS)
    x0, u = np.array([0.0, -3.0, 0.3, 1.0]), np.array([0.0, 0.0])
    for mode in ("random", "constant"):
        draw = DisturbanceDraw(scenario.disturbance, mode, (0, 3, 1))
        a, b = scenario_plant(scenario, draw=draw), scenario_plant(scenario, draw=draw)
        xa, xb = x0, x0
        for _ in range(5):
            xa, xb = a.step(xa, u), b.step(xb, u)
        np.testing.assert_array_equal(xa, xb)
        assert not np.allclose(xa, scenario_plant(scenario).step(x0, u))
        assert "rate disturbance" in a.description
    with pytest.raises(ConfigError, match="adversary"):
        scenario_plant(scenario, draw=DisturbanceDraw(scenario.disturbance, "worst-case")).step(x0, u)
    with pytest.raises(ConfigError, match="mode"):
        DisturbanceDraw(scenario.disturbance, "gentle")


def test_robust_certificate_and_study_end_to_end(tmp_path):
    scenario = tmp_path / "gusts.toml"
    scenario.write_text(tiny_gusts_text())
    done = svmpc_in_process("verify", "--scenario", str(scenario), "--eps", "0.2", "--beta", "0.01",
                  "--levels", "0,0.1,0.2,0.3,0.5,0.8", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "against the worst-case disturbance" in done.stdout
    done = svmpc_in_process("compare", "--scenario", str(scenario), "--robust", "--trials", "2", "--disturbance", "0,1",
                  "--workers", "1", "--no-certify",  # the robust value is certified above; the nominal is not
                  "--out", "out", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    results = json.loads((tmp_path / "out" / "results.json").read_text())
    assert {(r["disturbance_bound"], r["controller"]) for r in results["table"]} == {
        (s, c) for s in (0.0, 1.0) for c in ("sv-mpc", "sv-mpc-nominal", "baseline")}
    assert results["value"]["certified_level"] is not None
    assert results["value"]["disturbance"] == {"theta": 0.5, "v": 1.0}
    assert results["nominal_value"]["disturbance"] is None
    assert "certified set" in results["initial_states_from"]
    # the referee (l along the continuous path, disturbance held) judged every rollout, and sees more
    assert all(r["referee_failures"] >= r["failures"] for r in results["table"])
    assert (tmp_path / "out" / "compare.png").stat().st_size > 0


def test_the_nominal_controller_needs_a_robust_scenario(tmp_path):
    scenario = tmp_path / "calm.toml"
    scenario.write_text(tiny_gusts_text(**{"theta = 0.5": "theta = 0.0", "v = 1.0": "v = 0.0"}))
    done = svmpc_in_process("compare", "--scenario", str(scenario), "--controllers", "sv-mpc,sv-mpc-nominal",
                            "--disturbance", "0", cwd=tmp_path)
    assert done.returncode == 2 and "nothing to be robust to" in done.stderr


@pytest.mark.parametrize("args, fragment", [
    (("--disturbance", "0,-1"), "--disturbance"),
    (("--disturbance", "0,nan"), "--disturbance"),
    (("--controllers", "sv-mpc"), "--robust"),
    (("--mode", "gentle"), "--mode"),
    (("--trials", "0"), "--trials"),
])
def test_robustness_bad_input_is_one_line(tmp_path, args, fragment):
    scenario = tmp_path / "gusts.toml"
    scenario.write_text(tiny_gusts_text())
    done = svmpc_in_process("compare", "--scenario", str(scenario), "--robust", *args, cwd=tmp_path)
    assert done.returncode == 2, (done.stdout, done.stderr)
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and fragment in lines[0]


def test_robustness_needs_a_disturbance(tmp_path):
    scenario = tmp_path / "calm.toml"
    scenario.write_text(tiny_gusts_text(**{"theta = 0.5": "theta = 0.0", "v = 1.0": "v = 0.0"}))
    done = svmpc_in_process("compare", "--scenario", str(scenario), "--robust", cwd=tmp_path)
    assert done.returncode == 2 and "nothing to be robust to" in done.stderr
