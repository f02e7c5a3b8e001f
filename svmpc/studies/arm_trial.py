"""One arm trial: its plant (:class:`ArmPlant`), its rollout (:func:`run_trial`) and its result.

The plant is pinocchio ABA integrated with ``plant_substeps`` semi-implicit Euler substeps per MPC
step (finer than the MPC's Euler model), optionally with a plant error (:class:`PlantError`: link
inertias at a seeded corner, joint friction), a torque observer, a push, and the movers' judge; it
measures what a study judges (the spheres, the joint limits, the acceleration box, the mesh referee,
self-collisions).  The rollout is :func:`~svmpc.simulation.closed_loop.run_closed_loop` with an
:class:`EndEffectorTrace`.  :func:`initial_states` draws a study's seeded starts.  The study driver,
its summaries and table are :mod:`svmpc.studies.arm_study`; the job batch is
:mod:`svmpc.studies.arm_trial_batch`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Callable

import numpy as np
import pinocchio as pin

from svmpc.config.limits import MAX_PLANT_FRICTION
from svmpc.config.model_error_bounds import MAX_INERTIA_SHARE as MAX_INERTIA_ERROR
from svmpc.control.arm_controllers import braking_value_function, make_arm_controller
from svmpc.control.mpc_controller import MpcController
from svmpc.control.settings import MpcSettings
from svmpc.control.torque_observer import TorqueObserver
from svmpc.errors import ConfigError
from svmpc.geometry.arm_collision import ArmCollision
from svmpc.geometry.mesh_referee import MeshReferee
from svmpc.safety.braking_value import BrakingValueFunction
from svmpc.safety.value_function import SafetyValueFunction
from svmpc.scenarios.arm_scenario import ArmScenario
from svmpc.scenarios.arm_setup import arm_collision
from svmpc.simulation.closed_loop import Plant, run_closed_loop
from svmpc.simulation.inertia_error import link_scales, scaled_links
from svmpc.studies.arm_arrival import ArrivalWatch, trial_route
from svmpc.systems.fixed_base_arm import FixedBaseArm

if TYPE_CHECKING:
    from svmpc.studies.arm_movers import MoverJudge, MoverTrial

@dataclass(frozen=True)
class TrialResult:
    """One closed-loop rollout of one method from one initial state."""

    method: str
    trial: int
    success: bool
    collided: bool
    joint_limits_violated: bool
    min_distance: float
    cost: float
    final_distance: float
    acceleration_violation_steps: int
    max_acceleration_excess: float
    fallbacks: int
    solve_times: tuple[float, ...] = field(repr=False)
    ee_path: tuple[tuple[float, float, float], ...] = field(repr=False)
    closest_distances: tuple[float, ...] = field(repr=False, default=())  # per control step, m
    friction_acceleration_bound: float = 0.0  # rad/s^2: what unmodelled plant friction can add (0 without)
    joint_path: tuple[tuple[float, ...], ...] = field(repr=False, default=())  # q per step (replays only)
    plan_paths: tuple[tuple[tuple[float, float, float], ...], ...] = field(repr=False, default=())  # EE plans
    # the mesh referee's (the URDF's collision meshes, every substep; None: not refereed)
    mesh_min_distance: float | None = None  # m, the smallest signed mesh-obstacle distance
    mesh_collided: bool | None = None  # a mesh touched or entered an obstacle
    # arrival (the scenario's [task] arrival_radius / arrival_speed at a control instant): the trial ends there
    arrived: bool = False
    arrival_time: float | None = None  # s from the start (None: not arrived before the timeout)
    # MuJoCo's robot-obstacle contacts (the MuJoCo plant only, svmpc.studies.arm_plants; None: svmpc's plant)
    contact_min_distance: float | None = None  # m, the smallest signed contact distance (at most the 5 cm gap)
    contact_collided: bool | None = None  # a link's collision geometry touched or entered an obstacle
    # self-collision ([collision] self = true; None otherwise), every substep: two of the arm's spheres overlap
    # (a failure, as an obstacle collision), and the mesh self referee's verdict (None: not refereed)
    self_collided: bool | None = None
    self_min_distance: float | None = None  # m, the smallest sphere-pair distance
    mesh_self_collided: bool | None = None  # two URDF collision meshes of links that can touch met
    mesh_self_min_distance: float | None = None  # m, the smallest mesh-pair distance (0: in contact)
    # moving obstacles ([[movers]], svmpc.studies.arm_movers; None: the scenario has none): the spheres' and the
    # meshes' clearance to the movers' true positions at every substep, contacts while moving and at rest
    mover_min_distance: float | None = None
    mover_moving_min_distance: float | None = None
    mover_collided: bool | None = None
    mover_rest_contact: bool | None = None
    mesh_mover_min_distance: float | None = None
    mesh_mover_moving_min_distance: float | None = None
    mesh_mover_collided: bool | None = None
    mesh_mover_rest_contact: bool | None = None
    # MuJoCo's robot-mover contacts (the MuJoCo plant among movers; None otherwise): the closest while moving
    # (at most the 5 cm gap), contacts while moving and at rest
    contact_mover_moving_min_distance: float | None = None
    contact_mover_collided: bool | None = None
    contact_mover_rest_contact: bool | None = None
    protective_stops: int = 0  # SSM: protective stops triggered
    protective_stop_steps: int = 0  # SSM: control steps spent stopped

    @property
    def reached(self) -> bool:
        """Arrived at the goal without a collision or a limit left on the way."""
        return self.arrived and self.success


REFEREES = ("mesh", "none")  # the study's second judge: the URDF's collision meshes, or none
PLANTS = ("svmpc", "mujoco")  # the closed loop's plant: pinocchio ABA (ArmPlant) or MuJoCo (arm_plants)


def segment_hits_obstacle(p0: np.ndarray, p1: np.ndarray, collision: ArmCollision, samples: int = 200) -> bool:
    """True when the straight segment p0 -> p1 passes through an obstacle."""
    points = p0 + np.linspace(0.0, 1.0, samples)[:, None] * (p1 - p0)
    return any(bool(np.any(shape.signed_distance(points) < 0.0)) for shape in collision.obstacles)


ARM_STARTS = ("uniform", "band")  # the scenario's initial-state box, or its states pushed into the boundary band
BAND_WIDTH = 0.02  # m: band starts have 0 <= V_b(x0) < BAND_WIDTH


def initial_states(
    scenario: ArmScenario, robot: FixedBaseArm, braking: SafetyValueFunction, count: int | None = None,
    starts: str = "uniform",
) -> np.ndarray:
    """Seeded initial states from {V_b >= 0}, collision free, whose straight way to the goal is blocked.

    ``starts = "band"`` keeps the same draws' postures and pushes each into the boundary band
    {0 <= V_b < BAND_WIDTH}: a level is drawn uniform in the band and the velocity scaled up (bisection on the
    factor, at most to the joints' speed limits) until V_b falls to it; a draw whose fastest version stays
    above the level is skipped.
    """
    if starts not in ARM_STARTS:
        raise ConfigError(f"starts must be one of {', '.join(ARM_STARTS)}, got {starts!r}")
    cfg = scenario.initial_states
    count = cfg.count if count is None else count
    rng = np.random.default_rng(cfg.seed)
    collision = arm_collision(scenario, robot)
    goal = np.array(scenario.task.goal)
    posture, posture_jitter = np.array(cfg.posture), np.array(cfg.posture_jitter)
    velocity, velocity_jitter = np.array(cfg.velocity), np.array(cfg.velocity_jitter)
    states: list[np.ndarray] = []
    rejected = {"in collision": 0, "in self-collision": 0, "straight way to the goal not blocked": 0,
                "outside the braking set": 0, "not pushed into the band": 0}
    for _ in range(2000 * count):
        q = posture + rng.uniform(-posture_jitter, posture_jitter)
        v = velocity + rng.uniform(-velocity_jitter, velocity_jitter)
        x = np.concatenate([q, v])
        if float(collision.pair_distances(q).min()) < 0.0:
            rejected["in collision"] += 1
            continue
        if collision.self_collision is not None and collision.self_collision.min_distance(q) < 0.0:
            rejected["in self-collision"] += 1
            continue
        if cfg.blocked_path and not segment_hits_obstacle(robot.ee_position(q), goal, collision):
            rejected["straight way to the goal not blocked"] += 1
            continue
        if braking.value(x) < 0.0:
            rejected["outside the braking set"] += 1
            continue
        if starts == "band":
            x = _into_band(x, robot, braking, float(rng.uniform(0.0, BAND_WIDTH)))
            if x is None:
                rejected["not pushed into the band"] += 1
                continue
        states.append(x)
        if len(states) == count:
            return np.array(states)
    reasons = ", ".join(f"{n} {why}" for why, n in rejected.items() if n)
    raise ConfigError(f"{scenario.name}: could draw only {len(states)} of {count} initial states in "
                      f"{2000 * count} draws (rejected: {reasons}); widen [initial_states] or check the limits")


def _into_band(x: np.ndarray, robot: FixedBaseArm, braking: SafetyValueFunction, level: float,
               iterations: int = 30) -> np.ndarray | None:
    """``x`` with its velocity scaled so that 0 <= V_b <= ``level`` (< BAND_WIDTH), just below it, or None (no
    factor up to the speed limits reaches it)."""
    q, v = x[: robot.nq], x[robot.nq:]

    def scaled(factor: float) -> np.ndarray:
        return np.concatenate([q, factor * v])

    if braking.value(x) <= level:
        return x
    speed = np.max(np.abs(v) / robot.v_max)
    if speed <= 0.0:
        return None
    low, high = 1.0, 1.0 / speed  # V_b > level at low
    if high <= low or braking.value(scaled(high)) > level:
        return None
    for _ in range(iterations):  # keep V_b(low) > level >= V_b(high)
        middle = 0.5 * (low + high)
        if braking.value(scaled(middle)) > level:
            low = middle
        else:
            high = middle
    x = scaled(high)
    return x if braking.value(x) >= 0.0 else None


def run_trial(
    method: str,
    trial: int,
    x0: np.ndarray,
    scenario: ArmScenario,
    robot: FixedBaseArm,
    value_function: SafetyValueFunction | None,
    settings: MpcSettings,
    observe: Callable[[MpcController], None] | None = None,
    record: bool = False,
    friction: "PlantError | None" = None,
    controller: MpcController | None = None,
    referee: MeshReferee | None = None,
    routed: bool | None = None,
    torque_observer: bool = False,
    plant_factory: "Callable[..., ArmPlant] | None" = None,
    movers: "MoverTrial | None" = None,
) -> TrialResult:
    """Roll one controller out on the plant until it arrives or the task's duration (its timeout) has
    passed (``observe(controller)`` after every step).

    Arrival (:class:`~svmpc.studies.arm_arrival.ArrivalWatch`): the end effector within the task's
    ``arrival_radius`` of the goal with every joint slower than ``arrival_speed``; the goal cost's
    joint-velocity weight rises near the goal so that the arm comes to rest there.  With the task's
    ``route = "joint"`` (or ``routed``) the cost leads the arm along a joint route around the obstacles
    (:func:`~svmpc.studies.arm_arrival.trial_route`), the same for every method.  A collision does
    not end the trial (the study judges the whole rollout).  The loop is :func:`~svmpc.simulation.closed_loop.run_closed_loop` on the :class:`ArmPlant` (which
    measures what the study judges) with an :class:`EndEffectorTrace` (path, cost, plans).
    ``controller`` (of this method; reset before the rollout) is reused instead of building a new one;
    ``record`` keeps the joint path and the end-effector path of every plan (for a replay); ``referee``
    (:func:`~svmpc.scenarios.arm_setup.mesh_referee`) also judges every substep by the URDF's meshes;
    ``friction`` is what the plant has that the model lacks (:class:`PlantError`; its link inertias are
    trial ``trial``'s corner); ``torque_observer`` puts a :class:`~svmpc.control.torque_observer.TorqueObserver`
    between the controller and the plant;
    ``plant_factory(scenario, robot, friction, referee, trial, observer)`` builds another plant than
    :class:`ArmPlant` (:func:`~svmpc.studies.arm_plants.plant_factory`: MuJoCo's); ``movers``
    (:class:`~svmpc.studies.arm_movers.MoverTrial`) feeds the movers' observations to the controller
    before every step and judges every plant substep against their true positions."""
    if controller is None:
        controller = make_arm_controller(scenario, value_function, settings, robot)
    stated = scenario.model_error
    observer = (TorqueObserver(robot, scenario.task.time_step, scenario.task.plant_substeps)
                if torque_observer or (stated is not None and stated.observer) else None)
    plant = (plant_factory or ArmPlant)(scenario, robot, friction, referee, trial, observer,
                                        movers=None if movers is None else movers.judge)
    trace = EndEffectorTrace(robot, np.array(scenario.task.goal), scenario.task.time_step, x0, record, observe)
    route = None
    if scenario.task.route == "joint" if routed is None else routed:
        braking = (value_function if isinstance(value_function, BrakingValueFunction)
                   else braking_value_function(scenario, robot))  # the route is the same for every method
        _, route = trial_route(scenario.task, robot, plant.collision, braking, x0[: robot.nq], settings.value_margin)
    watch = ArrivalWatch(scenario.task, robot.ee_position, robot.nq, route=route)
    before_step = watch.before_step
    if movers is not None:
        movers.start()

        def before_step(k: int, x: np.ndarray, controller: MpcController) -> None:
            movers.before_step(k, x, controller)
            watch.before_step(k, x, controller)
    run_closed_loop(controller, plant.closed_loop_plant(), x0, scenario.task.steps, stop_on_failure=False,
                    before_step=before_step, after_step=trace.after_step, stop_when=watch.stop_when)
    final = float(np.linalg.norm(np.array(trace.path[-1]) - trace.goal))
    result = plant.trial_result(method, trial, trace.cost + final, final, controller, trace.path)
    if watch.arrival_step is not None:
        result = replace(result, arrived=True, arrival_time=watch.arrival_step * scenario.task.time_step)
    if record:
        result = replace(result, joint_path=tuple(trace.joints), plan_paths=tuple(trace.plans))
    return result


class EndEffectorTrace:
    """The end-effector path of a rollout and its cost, sum over steps of dt ||p - goal|| (plus the final
    distance, added by the caller); with ``record`` also the joint path and every plan's end-effector path.

    ``after_step`` is the closed loop's hook (:func:`~svmpc.simulation.closed_loop.run_closed_loop`).
    """

    def __init__(self, robot: FixedBaseArm, goal: np.ndarray, time_step: float, x0: np.ndarray,
                 record: bool = False, observe: Callable[[MpcController], None] | None = None):
        self.robot, self.goal, self.time_step = robot, goal, time_step
        self.record, self.observe = record, observe
        self.n = robot.nq
        q = np.array(x0[: self.n], dtype=float)
        self.path: list[tuple] = [tuple(robot.ee_position(q))]
        self.joints: list[tuple[float, ...]] = [tuple(q)] if record else []
        self.plans: list[tuple[tuple[float, float, float], ...]] = []
        self.cost = 0.0

    def after_step(self, _k: int, x: np.ndarray, controller: MpcController) -> None:
        """Record the stepped state ``x`` (and the plan the controller applied)."""
        robot, n = self.robot, self.n
        if self.observe is not None:
            self.observe(controller)
        if self.record:
            planned = controller.planned_states
            points = [robot.ee_position(s[:n]) for s in planned] if planned is not None else [self.path[-1]]
            self.plans.append(tuple(tuple(float(c) for c in p) for p in points))
        q = x[:n]
        p = robot.ee_position(q)
        self.path.append(tuple(float(c) for c in p))
        if self.record:
            self.joints.append(tuple(float(c) for c in q))
        self.cost += self.time_step * float(np.linalg.norm(p - self.goal))


@dataclass(frozen=True)
class PlantError:
    """What the plant has and the MPC's model does not: joint friction tau_f = -damping v - coulomb
    tanh(v / 0.01) (per joint), and each link's mass and rotational inertia times 1 +/- ``inertia``
    (a seeded corner per trial and link: :func:`~svmpc.simulation.inertia_error.link_scales`)."""

    damping: float = 0.0  # N·m·s/rad
    coulomb: float = 0.0  # N·m
    inertia: float = 0.0  # relative: 0.1 is +/-10 %

    def __post_init__(self) -> None:
        for name in ("damping", "coulomb", "inertia"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ConfigError(f"plant {name} must be finite and >= 0, got {value}")
        for name in ("damping", "coulomb"):  # beyond this the plant's rollout diverges to non-finite states
            if getattr(self, name) > MAX_PLANT_FRICTION:
                raise ConfigError(f"plant {name} {getattr(self, name):g} is more than {MAX_PLANT_FRICTION:g} "
                                  f"(N·m·s/rad, N·m): more than any arm's torque limits")
        if self.inertia >= MAX_INERTIA_ERROR:
            raise ConfigError(f"--plant-inertia must be below {MAX_INERTIA_ERROR:g} (a link's mass stays "
                              f"positive), got {self.inertia:g}")

    @property
    def is_zero(self) -> bool:
        """True when the plant is the model."""
        return self.damping == 0.0 and self.coulomb == 0.0 and self.inertia == 0.0

    @property
    def has_friction(self) -> bool:
        """True when the plant has unmodelled joint friction."""
        return self.damping != 0.0 or self.coulomb != 0.0

    def torque(self, v: np.ndarray) -> np.ndarray:
        """The friction torque at joint speeds v."""
        return -self.damping * v - self.coulomb * np.tanh(v / 0.01)


class ArmPlant:
    """The study's plant: ABA integrated with ``plant_substeps`` semi-implicit Euler substeps per MPC step.

    It records what the study judges: the closest sphere-obstacle approach (a collision if < 0), joint range
    and speed violations, and the steps whose accelerations leave the box by more than 1 %.
    :meth:`closed_loop_plant` is the same plant on states x = (q, v), for
    :func:`~svmpc.simulation.closed_loop.run_closed_loop`: its failure margin of a stepped state is the
    minimum over the step's substeps of l = min(sphere-obstacle distances, joint-range margins, speed
    margins), negative exactly when the step collided or left the joint or speed limits.

    With a ``referee`` (:class:`~svmpc.geometry.mesh_referee.MeshReferee`) it also keeps the smallest
    signed distance between the URDF's collision meshes and the obstacles over every substep
    (``mesh_min_distance``) and whether it went below 0 (``mesh_entered``); the spheres still decide success.
    """

    def __init__(self, scenario: ArmScenario, robot: FixedBaseArm,
                 friction: PlantError | None = None, referee: MeshReferee | None = None,
                 trial: int = 0, observer: TorqueObserver | None = None, movers: "MoverJudge | None" = None,
                 push: Callable[[np.ndarray], np.ndarray] | None = None,
                 scales: tuple[float, ...] | None = None):
        self.robot = robot
        # a joint-acceleration disturbance: push(x) at each period's start state, added at every substep
        self.push, self._push_now = push, None
        self.movers = movers  # judges every substep against the moving obstacles (svmpc.studies.arm_movers)
        self.substeps_done = 0
        error = None if friction is None or friction.is_zero else friction
        self.friction = error if error is not None and error.has_friction else None
        # the plant's dynamics: the model's, or with every link's inertia at a seeded corner of +/- inertia
        self.scales = (scales if scales is not None else None if error is None or error.inertia == 0.0
                       else link_scales(robot, error.inertia, scenario.initial_states.seed, trial))
        self.model = robot.model if self.scales is None else scaled_links(robot.model, self.scales)
        self.observer = observer
        if observer is not None:
            observer.reset()
        self.collision = arm_collision(scenario, robot)
        self.a_lo = np.array(scenario.acceleration_lower)
        self.a_hi = np.array(scenario.acceleration_upper)
        self.substeps = scenario.task.plant_substeps
        self.h = scenario.task.time_step / self.substeps
        self.data = self.model.createData()
        self.min_distance, self.entered, self.limits_bad = math.inf, False, False
        self.acceleration_steps, self.acceleration_excess = 0, 0.0
        self.closest: list[float] = []
        self.friction_bound = 0.0  # sup over visited states of max_i sum_j |M^-1(q)_ij| (damping |v_j| + coulomb)
        self.speed_limit = robot.v_max * (1.0 + 1e-3)
        self.step_margin = math.inf  # the last step's failure margin (min over its substeps)
        self.referee = referee
        self.mesh_min_distance, self.mesh_entered = math.inf, False
        # [collision] self = true: the arm's sphere pairs, and the meshes' (with a referee)
        self.self_pairs = self.collision.self_collision
        self.self_min_distance, self.self_entered = math.inf, False
        self.self_referee = None if referee is None else referee.self_referee
        self.mesh_self_min_distance, self.mesh_self_entered = math.inf, False

    def step(self, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One MPC period under the torques ``u``: the new (q, v)."""
        robot, model, data = self.robot, self.model, self.data
        a_lo, a_hi = self.a_lo, self.a_hi
        q0, v0 = q, v
        if self.observer is not None:
            u = self.observer.command(u)
        if self.push is not None:
            self._push_now = np.asarray(self.push(np.concatenate([q, v])), dtype=float)
        step_bad = False
        step_closest = step_margin = math.inf
        for _ in range(self.substeps):
            if self.friction is not None:
                inverse = pin.computeMinverse(model, data, q)
                inverse = np.triu(inverse) + np.triu(inverse, 1).T
                bound = np.abs(inverse) @ (self.friction.damping * np.abs(v) + self.friction.coulomb)
                self.friction_bound = max(self.friction_bound, float(np.max(bound)))
            q, v, a = self._substep(q, v, u if self.friction is None else u + self.friction.torque(v))
            excess = float(np.max(np.maximum(a_lo - a, a - a_hi)))
            if excess > 1e-2 * float(np.min(a_hi)):
                step_bad = True
            self.acceleration_excess = max(self.acceleration_excess, excess)
            d = float(self.collision.pair_distances(q).min())
            step_closest = min(step_closest, d)
            self.min_distance = min(self.min_distance, d)
            self.entered |= d < 0.0
            if self.self_pairs is not None:
                d_self = self.self_pairs.min_distance(q)
                self.self_min_distance = min(self.self_min_distance, d_self)
                self.self_entered |= d_self < 0.0
                d = min(d, d_self)  # the step's failure margin
                if self.self_referee is not None:
                    self.mesh_self_min_distance = self.self_referee.min_distance_below(q, self.mesh_self_min_distance)
                    self.mesh_self_entered |= self.mesh_self_min_distance <= 0.0
            if self.referee is not None:  # only a pair that can lower the running minimum is computed
                self.mesh_min_distance = self.referee.min_distance_below(q, self.mesh_min_distance)
                self.mesh_entered |= self.mesh_min_distance < 0.0
            self.substeps_done += 1
            if self.movers is not None:
                self.movers.judge(q, v, self.substeps_done * self.h)
            self.limits_bad |= bool(np.any(q < robot.q_lower) or np.any(q > robot.q_upper))
            self.limits_bad |= bool(np.any(np.abs(v) > self.speed_limit))
            step_margin = min(step_margin, d, self._limit_margin(q, v))
        self.acceleration_steps += int(step_bad)
        self.closest.append(step_closest)
        self.step_margin = step_margin
        if self.observer is not None:
            self.observer.observe(q0, v0, u, v)
        return q, v

    def _substep(self, q: np.ndarray, v: np.ndarray, torque: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One substep of the integrator under ``torque``: the new (q, v) and the acceleration it used."""
        a = pin.aba(self.model, self.data, q, v, torque)
        if self._push_now is not None:
            a = a + self._push_now
        v = v + self.h * a
        return q + self.h * v, v, a

    def description(self) -> str:
        """One line: the plant's dynamics and integrator."""
        return f"pinocchio ABA, {self.substeps} semi-implicit Euler substeps"

    def _limit_margin(self, q: np.ndarray, v: np.ndarray) -> float:
        robot = self.robot
        return min(float(np.min(q - robot.q_lower)), float(np.min(robot.q_upper - q)),
                   float(np.min(self.speed_limit - np.abs(v))))

    def failure_margin(self, q: np.ndarray, v: np.ndarray) -> float:
        """l at (q, v): min(sphere-obstacle distances, self pair distances if checked, joint-range margins, speed
        margins)."""
        d = float(self.collision.pair_distances(q).min())
        if self.self_pairs is not None:
            d = min(d, self.self_pairs.min_distance(q))
        return min(d, self._limit_margin(q, v))

    def closed_loop_plant(self) -> Plant:
        """This plant on states x = (q, v) (its counters keep what the study judges)."""
        n = self.robot.nq
        stepped: dict[str, np.ndarray | None] = {"state": None}

        def step(x: np.ndarray, u: np.ndarray) -> np.ndarray:
            q, v = self.step(np.array(x[:n], dtype=float), np.array(x[n:], dtype=float), u)
            stepped["state"] = np.concatenate([q, v])
            return stepped["state"].copy()

        def failure_margin(x: np.ndarray) -> float:
            if stepped["state"] is not None and np.array_equal(stepped["state"], x):
                return self.step_margin  # over the substeps, so a graze between control instants counts
            return self.failure_margin(np.asarray(x[:n], dtype=float), np.asarray(x[n:], dtype=float))

        text = self.description()
        if self.friction is not None:
            text += f"; joint friction {self.friction.damping:g} N·m·s/rad, {self.friction.coulomb:g} N·m"
        if self.scales is not None:
            text += "; link inertias x " + ", ".join(f"{s:g}" for s in self.scales)
        if self.observer is not None:
            text += "; a joint-torque observer adds the last period's missed torque"
        return Plant(step=step, failure_margin=failure_margin, description=text)

    def trial_result(self, method: str, trial: int, cost: float, final: float, controller: MpcController,
                     path: list) -> TrialResult:
        movers = {} if self.movers is None else self.movers.fields()
        stops = {"protective_stops": int(getattr(controller, "protective_stops", 0)),
                 "protective_stop_steps": int(getattr(controller, "stop_steps", 0))}
        return TrialResult(
            method=method,
            trial=trial,
            success=(not self.entered and not self.self_entered and not self.limits_bad
                     and not movers.get("mover_collided", False)),
            collided=self.entered,
            joint_limits_violated=self.limits_bad,
            min_distance=float(self.min_distance),
            cost=cost,
            final_distance=final,
            acceleration_violation_steps=self.acceleration_steps,
            max_acceleration_excess=max(self.acceleration_excess, 0.0),
            friction_acceleration_bound=self.friction_bound,
            fallbacks=controller.fallback_count,
            solve_times=tuple(r.solve_time for r in controller.records),
            ee_path=tuple(path),
            closest_distances=tuple(self.closest),
            mesh_min_distance=None if self.referee is None else float(self.mesh_min_distance),
            mesh_collided=None if self.referee is None else bool(self.mesh_entered),
            self_collided=None if self.self_pairs is None else bool(self.self_entered),
            self_min_distance=None if self.self_pairs is None else float(self.self_min_distance),
            mesh_self_collided=None if self.self_referee is None else bool(self.mesh_self_entered),
            mesh_self_min_distance=None if self.self_referee is None else float(self.mesh_self_min_distance),
            **movers, **stops,
        )
