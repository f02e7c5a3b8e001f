"""The limits policy: every bound svmpc puts on what a user may ask for, with its reason.

A request beyond a limit is refused with one :class:`~svmpc.errors.ConfigError`
line before anything is allocated or computed (docs/limits.md lists them).  The
worker count is the exception: it is capped, with a one-line note, because a
smaller pool gives the same results.
"""

from __future__ import annotations

import math
import os
from typing import Callable, Iterable

from svmpc.errors import ConfigError

# ---------------------------------------------------------------- input files
# A scenario file is a few hundred lines; one with thousands of obstacles is ~100 KB.
MAX_SCENARIO_FILE_BYTES = 1 * 2**20
# The largest magnitude a scenario file's real number may have: SI units of a robot's world stay far below it,
# and beyond it grids, rates and distances overflow (an arena bound of 1e308 became inf in float32).
MAX_FILE_NUMBER = 1e9
# A task is a goal, <= 32 waypoints and four weights: a few hundred characters.  The same bound
# holds for a planner's reply, which may come from an untrusted language model.
MAX_TASK_TEXT_CHARS = 64_000
MAX_TASK_FILE_BYTES = 4 * MAX_TASK_TEXT_CHARS  # UTF-8 takes at most 4 bytes a character
# JSON records beside learned values (manifest, verification record): the largest
# shipped one is under 2 KB.
MAX_RECORD_FILE_BYTES = 8 * 2**20
# Weights of a learned value (params.npz): the shipped network is 140 KB; 64 MiB is a network
# hundreds of times wider, far beyond what trains on this machine.
MAX_CHECKPOINT_PARAMS_BYTES = 64 * 2**20
# Nesting of tables and arrays in TOML and JSON inputs: our formats use at most 3 levels; deeper
# documents only serve to exhaust the parser's recursion.
MAX_NESTING_DEPTH = 32

# A robot's URDF: the largest in example-robot-data (tiago_dual.urdf) is 211 KB, the shipped arms'
# 11-21 KB; read whole before parsing, so this bounds the parser's memory (a 1 GiB URDF peaked at 4.6 GB).
MAX_URDF_FILE_BYTES = 4 * 2**20
# One mesh file a URDF references (STL, DAE, OBJ...): the largest the shipped arms use is 4.8 MB
# (z1_Link01.dae); all of a URDF's meshes together may hold a few times that many bytes.
MAX_MESH_FILE_BYTES = 64 * 2**20
MAX_URDF_MESH_BYTES = 256 * 2**20
# Links (and joints) of one URDF: a PR2 has ~90 links, a dual-arm TIAGo ~120.
MAX_URDF_LINKS = 512
# Joints an arm scenario controls: the shipped arms have 6-7; the MPC's state has 2 entries a joint and
# each step's QP grows with their square, and spheres, reach radii and braking paths with their count.
MAX_ARM_JOINTS = 32
# A link's mass and the entries of its inertia matrix: a whole 1,000 kg-payload industrial arm weighs
# 4.7 t; masses beyond these are typos (1e308) whose dynamics overflow to inf and NaN.
MAX_LINK_MASS = 1e5  # kg
MAX_LINK_INERTIA = 1e5  # kg m^2

# ---------------------------------------------------------------- braking paths
# Samples of one braking path of the braking value (svmpc.safety.braking_value, and kMaxSamples of
# control/native/braking_value.hpp), taken every BRAKING_SAMPLE_STEP: 1,000 s of braking.  An arm
# scenario whose acceleration box makes a joint brake longer from its speed limit is refused when
# it is parsed; in the solver the same bound refuses a diverged iterate's endless path.
MAX_BRAKING_SAMPLES = 100_000
BRAKING_SAMPLE_STEP = 0.01  # s
MAX_BRAKING_TIME = MAX_BRAKING_SAMPLES * BRAKING_SAMPLE_STEP  # s

# ---------------------------------------------------------------- value grids
# jax indexes arrays with int32 and a 2**28-node grid takes ~100 GiB to solve (below): no machine
# this runs on solves more.  Checked when a scenario is parsed, so absurd shapes never reach numpy.
MAX_GRID_NODES = 2**28
# A value artifact holds float32 values (4 B a node) plus small vectors and its metadata.
MAX_ARTIFACT_BYTES = 4 * MAX_GRID_NODES + 16 * 2**20
# Bytes per grid node of a low-accuracy hj_reachability solve: values, target, two one-sided
# derivatives per axis, the Hamiltonian's temporaries and the integrator's stages (float32).
# Calibrated on the 50x50x50x30 Dubins grid (3.75 M nodes): 1,119 MiB peak RSS, of which about
# 350 MiB is the interpreter with jax, i.e. ~215 B per node for 4 axes.
BYTES_PER_NODE_BASE = 4 * 22
BYTES_PER_NODE_PER_AXIS = 4 * 8
# Sharded over D devices (svmpc.safety.grid_sharding) the same bytes a node hold for each device's
# rows of the leading axis: XLA's compiled step on 4 CPU devices holds 17 float32 arrays a local node
# ("low"; 24-30 "medium", 37 "very_high", halo buffers included; docs/scale.md), under the 54 above.
MEMORY_SHARE = 0.8  # of the available memory a solve may plan to use (the rest: the OS, other jobs)
# Devices one value solve may be sharded over (svmpc value --devices, [value] devices): 128 hosts of
# 8 GPUs, beyond any cluster a grid value runs on.  The grid bounds it further: the leading axis is
# split evenly, so the count must divide it (each device holds at least one of its nodes).
MAX_VALUE_DEVICES = 1024
# Processes of a multi-host solve (jax.distributed): one a host, as many as the devices at most.
MAX_VALUE_PROCESSES = MAX_VALUE_DEVICES

# ---------------------------------------------------------------- runs and studies
# Steps of one simulated run (duration / time_step, or --steps): an MPC step takes 1-15 ms, so
# 100,000 steps is up to ~25 min for one rollout; more is a typo (time_step = 1e-300).
MAX_SIMULATION_STEPS = 100_000
# m/s: a mover's speed bound at most (a thrown object); 1e9 m/s grew the observed set over everything and
# the solver's line search aborted the process on non-finite rows.
MAX_MOVER_SPEED = 100.0
# N·m·s/rad and N·m: a study plant's unmodelled damping and Coulomb friction at most, above the torque
# limits of any arm (the shipped: <= 320 N·m); beyond it the rollouts diverge to non-finite states.
MAX_PLANT_FRICTION = 1e4
# A disturbance bound of compare / sweep at most (a multiple of the scenario's [disturbance], or rad/s^2 on
# an arm); 1e300 diverged the rollouts.
MAX_DISTURBANCE_LEVEL = 1000.0
# CFL steps of one HJ value solve up to its max_time (the shipped car takes ~1,200; a step of a 50^3 x 30
# grid ~50 ms, so the bound is ~14 hours); beyond it the grid is far finer than the rates.
MAX_SOLVER_STEPS = 1_000_000
# Convergence checks of one solve (max_time / check_interval): each is a device round trip.
MAX_CONVERGENCE_CHECKS = 100_000
# Trials of a study or stress suite: each costs ~1 s per method; 100,000 x 6 methods is a week
# on this machine, and the per-trial records of more would not fit in memory.
MAX_TRIALS = 100_000
# Rollouts an arm's braking-set check may ask for (N per level of svmpc verify, --samples of svmpc value):
# each is ~0.1-0.3 s, so the bound is ~3-8 hours a level; as the studies' trial bound.  Also the states of
# one draw of a grid certificate (run as one batch: its dense path samples take ~100 MB at this bound).
MAX_CHECK_SAMPLES = 100_000
# Planning horizon (MPC nodes): the QP grows linearly and its solve faster; at h = 40 a step
# already takes ~14 ms, at 1000 it takes seconds.  Two nodes is the least a plan can have.
MIN_HORIZON = 2
MAX_HORIZON = 1000
# RK4 substeps of the plant per control step: the shipped scenarios use 4-10; each costs a model call.
MAX_PLANT_SUBSTEPS = 1000
# A language-model planner request (svmpc.tasks.chat_completions_client): a small local model on a
# CPU takes tens of seconds for a task; beyond 10 min the robot has long stopped waiting.
MAX_PLANNER_TIMEOUT = 600.0  # s
# Bytes of one chat-completions HTTP reply: the task (<= MAX_TASK_TEXT_CHARS characters, 4 bytes
# each in UTF-8) plus the response's envelope; more is a misbehaving server, not a task.
MAX_PLANNER_REPLY_BYTES = 4 * MAX_TASK_TEXT_CHARS + 64 * 2**10
# Cells of a parameter sweep (svmpc sweep --grid): each cell is a whole study (2 methods x trials);
# 64 cells x 2 x 20 trials is ~2,500 rollouts, about an hour on 2 cores, and the table and the
# figure stop being readable beyond that.  A bigger design is several sweeps.
MAX_SWEEP_CELLS = 64
# SV-MPC's value margin (svmpc sweep --grid margin=...): a value is a clearance in metres (the braking
# value of an arm, l's unit on a planar map), and a terminal margin beyond 1 m exceeds any shipped
# scenario's room among its obstacles, so SV-MPC's terminal set is empty.
MAX_VALUE_MARGIN = 1.0
# An arm's arrival tolerances (a scenario's [task] arrival_radius / arrival_speed, a task file's): the end
# effector within the radius of its goal with every joint slower than the speed.  Below 1 cm the MPC's
# 2 SQP iterations a step do not settle (docs/arms.md, "Arrival and reach"); beyond 20 cm "at the goal" means
# nothing on a 1 m arm.  Below 0.005 rad/s a rest is lost in the plant's 1e-3 integration noise over a
# step; beyond 1 rad/s a joint is not at rest.
MIN_ARRIVAL_RADIUS, MAX_ARRIVAL_RADIUS = 0.01, 0.2  # m
MIN_ARRIVAL_SPEED, MAX_ARRIVAL_SPEED = 0.005, 1.0  # rad/s, every joint
# SV-MPC's terminal level V_s(x_h) >= margin, the same default in TOML ([mpc] value_margin) and in
# MpcSettings: robustness against value error, demanded where attainable (MpcSettings docstring)
DEFAULT_VALUE_MARGIN = 0.1
# Characters of a --grid string: 3 parameters x 16 values of a few characters each fit in 300.
MAX_SWEEP_GRID_CHARS = 1000
# Seeds go to numpy's default_rng and to jax.random keys: both take 0 .. 2**32 - 1.
MAX_SEED = 2**32 - 1
# The job record of a run (OUT/jobs.jsonl, --resume).  One line holds one rollout's result: a
# 100,000-step rollout of a 14-state arm (states, solve times, QP iterations as base64) is ~17 MB,
# so 64 MiB a line leaves room; a line longer than that is not recorded (a --resume reruns the job).
# The whole record is held to 256 MiB: --resume streams it line by line, but keeps every result it
# decodes (~3/4 of the text), and a bigger record is not one svmpc wrote.  A run whose record is
# full stops recording (one note); its results are unaffected.
MAX_JOB_RECORD_LINE_BYTES = 64 * 2**20
MAX_JOB_RECORD_BYTES = 256 * 2**20


def check_range(value: int, option: str, low: int, high: int) -> int:
    """``value`` if ``low <= value <= high``, else one ConfigError line naming ``option``."""
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ConfigError(f"{option} must be an integer in [{low}, {high:,}], got {value!r}")
    return value


def check_bounded(value: float, where: str, low: float, high: float, unit: str) -> float:
    """A finite real ``value`` in [low, high], else one ConfigError line naming ``where``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or not low <= value <= high:
        raise ConfigError(f"{where} must be a number in [{low:g}, {high:g}] {unit}, got {value!r}")
    return float(value)


def check_trials(trials: int, option: str = "--trials") -> int:
    """A trial count in [1, MAX_TRIALS]."""
    return check_range(trials, option, 1, MAX_TRIALS)


def check_horizon(horizon: int, option: str = "--horizon") -> int:
    """A planning horizon in [MIN_HORIZON, MAX_HORIZON]."""
    return check_range(horizon, option, MIN_HORIZON, MAX_HORIZON)


def check_value_margin(margin: float, option: str = "--grid margin") -> float:
    """A value margin in [0, MAX_VALUE_MARGIN]."""
    if not (isinstance(margin, (int, float)) and math.isfinite(margin) and 0.0 <= margin <= MAX_VALUE_MARGIN):
        raise ConfigError(f"{option}: each margin must be in [0, {MAX_VALUE_MARGIN:g}], got {margin!r}")
    return float(margin)


def check_seed(seed: int, option: str = "--seed") -> int:
    """A seed in [0, MAX_SEED]."""
    return check_range(seed, option, 0, MAX_SEED)


def check_steps(steps: int, option: str = "--steps", allow_zero: bool = True) -> int:
    """A step count in [0 or 1, MAX_SIMULATION_STEPS] (0 usually means "the task's")."""
    return check_range(steps, option, 0 if allow_zero else 1, MAX_SIMULATION_STEPS)


def check_run_length(duration: float, time_step: float, where: str) -> int:
    """Steps of a run of ``duration`` seconds at ``time_step``; refuses more than MAX_SIMULATION_STEPS."""
    steps = duration / time_step
    if not math.isfinite(steps) or steps > MAX_SIMULATION_STEPS:
        raise ConfigError(f"{where}: duration {duration:g} s at time step {time_step:g} s is "
                          f"{steps:.3g} steps, more than the {MAX_SIMULATION_STEPS:,} a run may take")
    return int(round(steps))


def resolve_workers(requested: int, jobs: int, note: Callable[[str], None], option: str = "--workers") -> int:
    """Worker processes for ``jobs`` jobs: 0 means one per core; capped at the cores and the jobs.

    A cap is reported through ``note`` in one line (not an error: fewer workers give the same results).
    """
    cores = os.cpu_count() or 1
    if isinstance(requested, bool) or not isinstance(requested, int) or requested < 0:
        raise ConfigError(f"{option} must be an integer >= 0 (0: one per core), got {requested!r}")
    workers = requested or cores
    capped = min(workers, cores, max(jobs, 1))
    if requested and capped < requested:
        reason = f"the {cores} cores" if capped == cores and cores < jobs else f"the {max(jobs, 1)} jobs"
        note(f"note: {option} {requested} capped at {capped} ({reason})")
    return capped


def grid_node_count(shape: Iterable[int]) -> int:
    """Nodes of a grid (exact: Python integers do not overflow)."""
    return math.prod(int(n) for n in shape)


def check_grid_nodes(shape: Iterable[int], where: str) -> None:
    """Refuse a grid of more than MAX_GRID_NODES nodes (checked when a scenario is parsed)."""
    shape = [int(n) for n in shape]
    nodes = grid_node_count(shape)
    if nodes > MAX_GRID_NODES:
        raise ConfigError(f"{where}: grid {shape} has {nodes:,} nodes, more than the {MAX_GRID_NODES:,} "
                          f"a value grid may have; use fewer nodes")


def estimated_solve_bytes(shape: tuple[int, ...], devices: int = 1) -> int:
    """Estimated peak memory of the solve on a grid of ``shape`` (excluding the interpreter), per device when
    its leading axis is split over ``devices``."""
    shape = tuple(int(n) for n in shape)
    rows = -(-shape[0] // devices)
    return rows * grid_node_count(shape[1:]) * (BYTES_PER_NODE_BASE + BYTES_PER_NODE_PER_AXIS * len(shape))


def available_memory_bytes() -> int | None:
    """Available RAM: psutil's where installed, else MemAvailable from /proc/meminfo, else the free
    physical pages (None where none can be read)."""
    try:
        import psutil

        return int(psutil.virtual_memory().available)
    except (ImportError, OSError, AttributeError):
        pass
    try:
        with open("/proc/meminfo") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (OSError, ValueError, AttributeError):
        return None


def check_value_devices(devices: int, option: str = "--devices") -> int:
    """A device count in [1, MAX_VALUE_DEVICES]."""
    return check_range(devices, option, 1, MAX_VALUE_DEVICES)


def devices_to_fit(shape: tuple[int, ...], capacity: float) -> int | None:
    """The least device count that divides the leading axis and gives each device at most ``capacity`` bytes."""
    leading = int(shape[0])
    for count in range(1, min(leading, MAX_VALUE_DEVICES) + 1):
        if leading % count == 0 and estimated_solve_bytes(shape, count) <= capacity:
            return count
    return None


def check_grid_fits(shape: tuple[int, ...], available: int | None = None, devices: int = 1,
                    devices_per_pool: int | None = None, pool: str = "available") -> None:
    """Refuse a grid whose solve would not fit in memory (before allocating).

    ``available`` is the memory of one pool (None: this host's available RAM) and ``devices_per_pool``
    how many of the solve's ``devices`` draw on it (default all of them: the CPU devices of one host;
    a GPU is a pool of its own).  The refusal says how many devices of that memory the grid would need.
    """
    per_device = estimated_solve_bytes(shape, devices)
    sharing = devices if devices_per_pool is None else devices_per_pool
    available = available_memory_bytes() if available is None else available
    if available is None or per_device * sharing <= MEMORY_SHARE * available:
        return
    nodes = f"value grid {list(shape)} ({grid_node_count(shape):,} nodes)"
    budget = f"more than {MEMORY_SHARE:.0%} of the {available / 2**30:.1f} GiB {pool}"
    if devices == 1 and sharing == 1:
        need = f"needs about {per_device / 2**30:.1f} GiB to solve, {budget}"
    else:
        need = (f"needs about {per_device / 2**30:.1f} GiB per device on {devices} devices "
                f"({per_device * sharing / 2**30:.1f} GiB for the {sharing} that share it), {budget}")
    enough = devices_to_fit(shape, MEMORY_SHARE * available)
    if enough is None:
        raise ConfigError(f"{nodes} {need}; no device count that divides its leading axis fits it: use fewer nodes")
    raise ConfigError(f"{nodes} {need}; it would need {enough} devices with {available / 2**30:.1f} GiB each "
                      f"(GPUs, or hosts through jax.distributed: docs/scale.md), or use fewer nodes")
