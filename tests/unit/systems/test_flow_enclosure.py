"""Validated interval enclosures of the flow: sampled trajectories never leave them."""

import numpy as np
import pytest

from svmpc.errors import ConfigError
from svmpc.systems.builtin_systems import builtin_system
from svmpc.systems.flow_enclosure import FlowEnclosure

FINE = 30  # RK4 steps per period of the reference trajectories (a multiple of every substep count below)


def _sampled_paths(system, lo, hi, control, period, rng, disturbance=None):
    """States at FINE + 1 times along the period from random points of each box (and its lower corner)."""
    x = lo + rng.uniform(0.0, 1.0, lo.shape) * (hi - lo)
    x[:50] = lo[:50]
    x[50:100] = hi[50:100]
    path = [x.copy()]
    for _ in range(FINE):
        x = system.rk4_step(x, control, period / FINE, 1, disturbance)
        path.append(x.copy())
    return np.stack(path)


@pytest.mark.parametrize("name, substeps", [("dubins4d", 1), ("dubins4d", 3), ("kinematic_bicycle4d", 2),
                                            ("kinematic_car5d", 3), ("double_integrator2d", 2)])
def test_the_enclosure_contains_sampled_trajectories(name, substeps):
    system = builtin_system(name)
    rng = np.random.default_rng(substeps)
    count = 1000
    lo = rng.uniform(system.state_lower, system.state_upper, (count, system.state_dim))
    hi = np.minimum(lo + rng.uniform(0.0, 0.25, lo.shape), system.state_upper)
    lo[:200, [a.state_index for a in system.saturated_axes]] = system.state_lower[  # start at a speed limit
        [a.state_index for a in system.saturated_axes]]
    control = rng.uniform(system.control_lower, system.control_upper, (count, system.control_dim))
    control[:300] = np.where(rng.uniform(size=(300, system.control_dim)) < 0.5, system.control_lower,
                             system.control_upper)
    period = 0.05
    enclosed = FlowEnclosure(system).enclose(lo, hi, control, control, period, substeps)
    assert enclosed.valid.all()
    path = _sampled_paths(system, lo, hi, control, period, rng)
    slack = 1e-12 * (1.0 + np.abs(path))  # the reference is RK4 in float64, not the exact flow
    p_lo, p_hi = enclosed.path_hull
    assert np.all((path >= p_lo - slack) & (path <= p_hi + slack))
    for k, (s_lo, s_hi) in enumerate(enclosed.path):  # each substep's box holds its own stretch
        stretch = path[k * FINE // substeps:(k + 1) * FINE // substeps + 1]
        assert np.all((stretch >= s_lo - slack[0]) & (stretch <= s_hi + slack[0]))
    end_lo, end_hi = enclosed.end
    assert np.all((path[-1] >= end_lo - slack[-1]) & (path[-1] <= end_hi + slack[-1]))
    # and it is tight: a 10 ms Dubins step from a 0.25 m box grows it by a few per cent at most
    assert np.median((end_hi - end_lo) / np.maximum(hi - lo, 1e-9)) < 1.2


def test_a_disturbance_box_is_enclosed_whatever_the_disturbance():
    system = builtin_system("dubins4d")
    rng = np.random.default_rng(4)
    lo = rng.uniform(system.state_lower, system.state_upper, (500, 4))
    hi = lo + 0.1
    control = np.zeros((500, 2))
    flow = FlowEnclosure(system, (0, 1), (0.3, 0.3))
    enclosed = flow.enclose(lo, hi, control, control, 0.1, 2)
    push = np.zeros((500, 4))
    push[:, :2] = rng.choice([-0.3, 0.3], size=(500, 2))
    end = _sampled_paths(system, lo, hi, control, 0.1, rng, push)[-1]
    assert np.all((end >= enclosed.end[0] - 1e-12) & (end <= enclosed.end[1] + 1e-12))
    plain = FlowEnclosure(system).enclose(lo, hi, control, control, 0.1, 2)
    assert np.all(enclosed.end[1][:, 0] - enclosed.end[0][:, 0] > plain.end[1][:, 0] - plain.end[0][:, 0])


def test_a_control_box_encloses_every_control_in_it():
    system = builtin_system("unicycle3d")
    lo = np.array([[0.0, 0.0, 0.0]])
    enclosed = FlowEnclosure(system).enclose(lo, lo, system.control_lower, system.control_upper, 0.2, 2)
    turns = np.linspace(-1.5, 1.5, 7)[:, None]
    starts = np.repeat(lo, 7, axis=0)
    end = _sampled_paths(system, starts, starts, turns, 0.2, np.random.default_rng(0))[-1]
    assert np.all((end >= enclosed.end[0] - 1e-12) & (end <= enclosed.end[1] + 1e-12))


def test_bad_arguments_are_config_errors():
    flow = FlowEnclosure(builtin_system("unicycle3d"))
    with pytest.raises(ConfigError, match="substeps"):
        flow.enclose(np.zeros((1, 3)), np.zeros((1, 3)), [0.0], [0.0], 0.1, 0)
