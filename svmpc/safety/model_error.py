"""Does the acceleration box survive the model error a user states?  A seeded search for a witness.

An arm scenario may state how far its model can be off (``[model_error]``): every link's mass and
rotational inertia within +/- ``inertia`` (relative) of the URDF's, and joint damping up to ``damping``
N·m·s/rad and Coulomb friction up to ``coulomb`` N·m that the model lacks.  The braking set brakes at
``braking_fraction`` of the acceleration box; the rest of the box, the *spare* (1 - braking_fraction) |box|,
is all that the plant's acceleration may differ from the model's while the box still holds.

The check searches (seeded) for a plant within the bounds (each link at a corner, 1 +/- inertia; the
largest friction), a state (q in the joint ranges, |v| up to the speed limits) and commands in the box under
which the plant's acceleration differs from the model's by more than the spare.  Such a witness shows that
the spare cannot absorb the stated error, so this certificate is impossible for it: the scenario is refused,
with the witness.  Two ways of commanding:

- ``observer = False``: the model's torque for the commanded acceleration, held (what the MPC and the
  braking policy send);
- ``observer = True``: the same plus the last period's missed torque
  (:class:`~svmpc.control.torque_observer.TorqueObserver`): what is left is the inertia error times the jump
  of the commanded acceleration between two periods, taken at its worst over the box (the sup of a linear
  map: sum_j |A_ij| (upper_j - lower_j), exact), and the change of the friction torque since the period the
  estimate was made from: damping times the speed change over 1.5 periods at the box's largest acceleration,
  plus 2 coulomb (a joint whose speed crosses zero flips its friction).  The observer needs one period before
  it has an estimate: the first period after it starts is the torques-held case.

Finding no witness among the samples is evidence, not proof: it is reported as "no witness in N".
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pinocchio as pin

from svmpc.config.model_error_bounds import MAX_INERTIA_SHARE, ModelErrorBounds
from svmpc.errors import ConfigError
from svmpc.systems.fixed_base_arm import FixedBaseArm

DEFAULT_WITNESS_SAMPLES = 2000


_CERTIFIED: dict[str, np.ndarray] = {}  # safety hash -> the certified deceleration error (one search a process)


def certified_decel_error(scenario: Any, robot: FixedBaseArm) -> np.ndarray | None:
    """The per-joint acceleration error the braking set must absorb for the scenario's ``[model_error]``
    (None without one); ConfigError, naming the witness, when the box cannot absorb it."""
    bounds = scenario.model_error
    if bounds is None:
        return None
    key = scenario.safety_hash()
    if key not in _CERTIFIED:
        witness = acceleration_witness(robot, bounds, np.array(scenario.acceleration_lower),
                                       np.array(scenario.acceleration_upper), scenario.braking_fraction,
                                       bounds.observer, seed=scenario.initial_states.seed,
                                       period=scenario.task.time_step)
        if not witness.certified:
            best = certifiable_inertia(robot, np.array(scenario.acceleration_lower),
                                       np.array(scenario.acceleration_upper), scenario.braking_fraction,
                                       bounds.observer, seed=scenario.initial_states.seed,
                                       period=scenario.task.time_step, bounds=bounds)
            raise ConfigError(f"{scenario.name}: [model_error] cannot be certified: {witness.line()}; this box "
                              f"certifies link inertias within +/-{100 * best:.1f} % at most (docs/arms.md, "
                              f"\"Model error\")")
        _CERTIFIED[key] = np.array(witness.error)
    return _CERTIFIED[key].copy()


@dataclass(frozen=True)
class ErrorWitness:
    """The worst plant found: its acceleration error per joint against the box's spare."""

    observer: bool
    samples: int
    error: tuple[float, ...]  # rad/s^2, the largest |a_plant - a_model| found per joint
    spare: tuple[float, ...]  # rad/s^2, (1 - braking_fraction) |box| per joint (the smaller side)
    joint: int  # 0-based, the joint of the largest error / spare
    scales: tuple[float, ...]  # the witness plant's link factors
    state: tuple[float, ...]  # (q, v) of the witness

    @property
    def ratio(self) -> float:
        """The largest error / spare (> 1: the box cannot be certified)."""
        return max(e / s for e, s in zip(self.error, self.spare))

    @property
    def certified(self) -> bool:
        """No witness: every sampled error stayed within the spare (evidence, not proof)."""
        return self.ratio <= 1.0

    def line(self) -> str:
        how = "with the torque observer" if self.observer else "torques held as commanded"
        j = self.joint
        if self.certified:
            return (f"{how}: no witness in {self.samples} seeded plants and states: the largest acceleration "
                    f"error is {100 * self.ratio:.0f} % of the box's spare (joint {j + 1}: {self.error[j]:.3g} "
                    f"of {self.spare[j]:.3g} rad/s^2)")
        return (f"{how}: joint {j + 1}'s acceleration can be off by {self.error[j]:.3g} rad/s^2, more than the "
                f"{self.spare[j]:.3g} rad/s^2 the box leaves the braking policy (link factors "
                f"{', '.join(f'{s:g}' for s in self.scales)})")


def _single_link_models(model: pin.Model) -> list[tuple[pin.Model, pin.Data]]:
    singles = []
    for link in range(1, model.njoints):
        single = model.copy()
        for j in range(1, model.njoints):
            if j != link:
                single.inertias[j] = pin.Inertia.Zero()
        singles.append((single, single.createData()))
    return singles


def _mass(model: pin.Model, data: pin.Data, q: np.ndarray) -> np.ndarray:
    m = pin.crba(model, data, q)
    return np.triu(m) + np.triu(m, 1).T


def acceleration_witness(robot: FixedBaseArm, bounds: ModelErrorBounds, lower: np.ndarray, upper: np.ndarray,
                         braking_fraction: float, observer: bool, samples: int = DEFAULT_WITNESS_SAMPLES,
                         seed: int = 0, *, period: float) -> ErrorWitness:
    """The largest acceleration error over seeded plants (link corners), states and commands in the box
    (``period``: the control period, s, over which the observer's estimate goes stale).

    The plant's dynamics are linear in its links' factors s: M(s) = sum_l s_l M_l, and the torque a link's
    inertia needs, tau_l(q, v, a), likewise, so one set of single-link models gives every corner.
    """
    model = robot.model
    n = robot.nq
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    spare = (1.0 - braking_fraction) * np.minimum(-lower, upper)
    if not np.all(spare > 0.0):
        spare = np.maximum(spare, 1e-12)  # braking at the whole box leaves nothing: any error is a witness
    singles = _single_link_models(model)
    # the observer's friction drift: the torque change since the estimate's period (rad/s^2 of speed change
    # over 1.5 periods at the box's largest acceleration), and a Coulomb flip at a zero crossing
    drift = bounds.damping * 1.5 * float(period) * np.maximum(-lower, upper) + 2.0 * bounds.coulomb
    rng = np.random.default_rng([int(seed), 0x40DE])
    worst = np.zeros(n)
    best_ratio, best_scales, best_state = -1.0, (), ()
    for _ in range(int(samples)):
        s = 1.0 + bounds.inertia * rng.choice((-1.0, 1.0), size=len(singles))
        q = rng.uniform(robot.q_lower, robot.q_upper)
        v = rng.uniform(-robot.v_max, robot.v_max)
        a = rng.uniform(lower, upper)
        masses = [_mass(m, d, q) for m, d in singles]
        nominal = sum(masses)
        plant_mass = sum(f * m for f, m in zip(s, masses))
        friction = bounds.damping * np.abs(v) + bounds.coulomb  # the worst sign: against the error's
        if observer:
            # the commanded acceleration jumps from a_prev to a between two periods; the missed torque of the
            # previous period is known, so what is left is the inertia error times the jump (at the same state),
            # at its worst over the box, and the friction's drift
            gain = np.abs(np.linalg.solve(plant_mass, plant_mass - nominal))
            error = gain @ (upper - lower) + np.abs(np.linalg.inv(plant_mass)) @ drift
        else:
            torques = [pin.rnea(m, d, q, v, a) for m, d in singles]
            residual = sum((f - 1.0) * t for f, t in zip(s, torques))  # M(s) a + h(s) - (M a + h)
            error = np.abs(np.linalg.solve(plant_mass, residual)) + np.abs(np.linalg.solve(plant_mass, friction))
        worst = np.maximum(worst, error)
        ratios = error / spare
        j = int(np.argmax(ratios))
        if ratios[j] > best_ratio:
            best_ratio = float(ratios[j])
            best_scales, best_state = tuple(float(f) for f in s), tuple(float(x) for x in np.concatenate([q, v]))
    joint = int(np.argmax(worst / spare))
    return ErrorWitness(observer, int(samples), tuple(float(e) for e in worst), tuple(float(x) for x in spare),
                        joint, best_scales, best_state)


def certifiable_inertia(robot: FixedBaseArm, lower: np.ndarray, upper: np.ndarray, braking_fraction: float,
                        observer: bool, samples: int = 500, seed: int = 0, steps: int = 12, *, period: float,
                        bounds: ModelErrorBounds | None = None) -> float:
    """The largest inertia share (bisection on [0, 0.5)) for which the search finds no witness, with the
    friction of ``bounds`` (none by default)."""
    low, high = 0.0, MAX_INERTIA_SHARE
    for _ in range(steps):
        middle = 0.5 * (low + high)
        stated = ModelErrorBounds(inertia=middle) if bounds is None else replace(bounds, inertia=middle)
        found = acceleration_witness(robot, stated, lower, upper, braking_fraction, observer, samples, seed,
                                     period=period)
        low, high = (middle, high) if found.certified else (low, middle)
    return low
