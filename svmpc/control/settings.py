"""Settings of the MPC controller."""

from __future__ import annotations

import math
from dataclasses import dataclass

from svmpc.config.limits import DEFAULT_VALUE_MARGIN
from svmpc.config.scenario_tables import LINE_SEARCHES, QP_SOLVERS  # as [mpc] line_search and qp_solver
from svmpc.errors import ConfigError


@dataclass(frozen=True)
class MpcSettings:
    """Horizon, time step and solver budget of one MPC (SV-MPC or baseline).

    ``max_sqp_iterations`` bounds the SQP iterations of each step (warm started,
    so 1-3 suffice); ``max_qp_iterations`` bounds CSQP's ADMM iterations per SQP
    iteration.  A plan is *feasible* when its largest unscaled constraint
    violation and its largest dynamics gap are at most ``constraint_tolerance``.
    ``value_margin`` is the level of the terminal constraint V_s(x_h) >= margin;
    With ``adaptive_value_margin`` (and a builder offering ``set_value_margin``)
    the demanded level is a ratchet over the rollout: it starts at
    min(value_margin, max(V_s(x_0), 0)), rises with V_s(x_0) up to value_margin
    and never follows V_s down (a reset starts it again).  The paper's guarantee
    needs only V_s(x_h) >= 0; the margin is extra robustness against
    value-function error, demanded where it is attainable.  From a state in the
    band 0 <= V_s < margin the plan must not lose value, instead of being
    infeasible at every step (which would leave only the fallback); and a value
    that errs low along the way cannot talk the demand down with it.  The
    terminal node also demands l(x_h) >= the level (the true V_s is <= l).
    ``value_scale`` multiplies that row for conditioning (stack-facts found x100
    best for its value function; with a braking-distance value, whose gradient is
    O(1), x10 took 75 QP iterations per step where x100 took 400-600; with the
    CSQP options below, x3 beat x10 on the Dubins grid value: docs/performance.md).

    CSQP options (mim_solvers 0.3.0; measured in docs/performance.md):
    ``termination_tolerance`` is CSQP's KKT tolerance (the plan check above, not
    this, decides feasibility); ``rho_update_interval`` is how often (in ADMM
    iterations) CSQP checks QP convergence and may adapt its penalty rho, which it
    does when its estimate differs from rho by more than ``adaptive_rho_tolerance``
    (an integer factor; rho restarts at 0.1 every solve, so it must adapt quickly:
    starting it from the last solve's rho was measured worse, docs/performance.md).  CSQP keeps its
    QP duals between solves (``reset_y`` is off), which is the dual warm start;
    ``shift_duals`` moves them one node earlier first, like the primal plan
    (measured worse: off by default).  ``time_budget`` (s) is the real-time mode:
    CSQP stops after that much wall time (``max_solve_time``) and its last
    accepted iterate is checked like any plan; each such step is recorded with
    ``budget_hit``.  None: no budget.  ``threads``: Crocoddyl's OpenMP threads over
    the nodes (used only when every node is C++, as the compiled nodes and the
    compiled arm rows are, and only in a process where no Crocoddyl model written in
    Python was ever made: Crocoddyl then turns multithreading off for good); 1 by
    default, since studies run one process per core.  One controller alone on a
    machine gains from more (docs/performance.md, "Arms").

    ``qp_solver`` is the QP of each SQP iteration.  "interior-point" (the default):
    svmpc's primal-dual interior-point method with a Riccati recursion over the stages
    (``native/interior_point_csqp.cpp``, compiled at first use, about 40 s once), inside
    CSQP's SQP, line search and plan check; 10-30 iterations a QP where ADMM takes up to
    its cap.  Its rows are elastic, so an infeasible linearisation gets the step of least
    violation; a QP it does not solve in 50 iterations, or one with an equality row, goes
    to ADMM.  "admm": CSQP's own ADMM QP (``max_qp_iterations``, ``rho_update_interval``,
    ...).  Where the extension cannot be built, "interior-point" runs ADMM and logs why
    once.  The arms keep ADMM (``arm_settings``): an interior-point iteration factorises
    the whole horizon, and on a 6-joint arm its ~30 a QP cost 3-4x ADMM's 50.
    ``qp_warm_start`` (interior-point only, default True) starts each QP after the first
    from the step 0 and the previous QP's multipliers: about half the iterations of a
    cold start, the same plans to the QP's tolerance (docs/performance.md, section 9).

    ``line_search`` is how CSQP accepts an SQP step.  "merit" (the default): the
    first of the step lengths 1, 1/2, ... that lowers the exact-penalty merit
    cost + mu (dynamics gaps + row violations, L1); ``merit_penalty`` is mu, and
    None (the default) lets CSQP set it to 10 x the largest multiplier of the
    current iterate, which an exact penalty needs.  "filter": CSQP's own default,
    a filter of size one, which accepts any step that lowers the cost, the gaps
    or the row violations; on the Dubins car at h = 40 it accepted steps that
    bought cost with dynamics gaps, the SQP cycled, and 9-20 % of the plans were
    rejected, against none with "merit" (docs/performance.md, "Rejected plans").
    ``cold_start_sqp_iterations`` bounds the SQP iterations of a step that has no
    previous plan to start from (the first step, or after a reset): its plan is
    the next step's warm start, and 3 iterations from zero controls left that
    one far enough from the optimum that the next 3 did not close its gaps.
    ``restart_after_rejection``: after a rejected plan the next step starts cold,
    from the fallback's remaining tail (the controls the plant is now given),
    instead of from the rejected plan shifted; measured fewer rejected plans in
    a row where the problem stays infeasible for a while (a start in the band).
    ``tail_guard``: a fallback step drops the last plan's tail when V_s at the actual
    state is in [0, terminal level): the tail has drifted from its plan (the plant
    is not the model), and the safe policy takes over at once, from a state where
    it is still certified, instead of when the tail runs out.  Below 0 the tail is
    kept (braking there is not certified; the plan may pass outside the set on a
    swerve its rows keep clear).  On for arms (``arm_settings``): on the paper's
    iiwa file a 14-step tail left the braking set and the braking policy then passed
    a joint limit by 2.2 mrad; off on the planar systems, whose studies were
    measured without it.
    """

    horizon: int = 20
    time_step: float = 0.01
    max_sqp_iterations: int = 3
    cold_start_sqp_iterations: int = 10
    restart_after_rejection: bool = True
    max_qp_iterations: int = 200
    constraint_tolerance: float = 1e-3
    value_margin: float = DEFAULT_VALUE_MARGIN  # as [mpc] value_margin in TOML
    value_scale: float = 3.0
    adaptive_value_margin: bool = True
    termination_tolerance: float = 1e-3
    rho_update_interval: int = 10
    adaptive_rho_tolerance: int = 2
    shift_duals: bool = False
    time_budget: float | None = None
    threads: int = 1
    line_search: str = "merit"
    merit_penalty: float | None = None
    tail_guard: bool = False
    qp_solver: str = "interior-point"
    qp_warm_start: bool = True

    def __post_init__(self) -> None:
        if self.horizon < 2:
            raise ConfigError(f"MpcSettings.horizon must be >= 2, got {self.horizon}")
        if not self.time_step > 0.0:
            raise ConfigError(f"MpcSettings.time_step must be > 0, got {self.time_step}")
        if self.max_sqp_iterations < 1 or self.max_qp_iterations < 1 or self.cold_start_sqp_iterations < 1:
            raise ConfigError("MpcSettings: iteration budgets must be >= 1")
        if not self.value_scale > 0.0:
            raise ConfigError(f"MpcSettings.value_scale must be > 0, got {self.value_scale}")
        if not self.termination_tolerance > 0.0:
            raise ConfigError(f"MpcSettings.termination_tolerance must be > 0, got {self.termination_tolerance}")
        if self.rho_update_interval < 1:
            raise ConfigError(f"MpcSettings.rho_update_interval must be >= 1, got {self.rho_update_interval}")
        if self.adaptive_rho_tolerance < 1:  # CSQP takes an integer factor (size_t)
            raise ConfigError(f"MpcSettings.adaptive_rho_tolerance must be >= 1, got {self.adaptive_rho_tolerance}")
        if isinstance(self.threads, bool) or not isinstance(self.threads, int) or not 1 <= self.threads <= 256:
            raise ConfigError(f"MpcSettings.threads must be an integer in [1, 256], got {self.threads!r}")
        if self.time_budget is not None and not self.time_budget > 0.0:
            raise ConfigError(f"MpcSettings.time_budget must be > 0 (seconds) or None, got {self.time_budget}")
        if not isinstance(self.qp_warm_start, bool):
            raise ConfigError(f"MpcSettings.qp_warm_start must be True or False, got {self.qp_warm_start!r}")
        if self.qp_solver not in QP_SOLVERS:
            raise ConfigError(f"MpcSettings.qp_solver must be one of {', '.join(QP_SOLVERS)}, got {self.qp_solver!r}")
        if self.line_search not in LINE_SEARCHES:
            raise ConfigError(f"MpcSettings.line_search must be one of {', '.join(LINE_SEARCHES)}, "
                              f"got {self.line_search!r}")
        if self.merit_penalty is not None and not (self.merit_penalty > 0.0 and math.isfinite(self.merit_penalty)):
            raise ConfigError(f"MpcSettings.merit_penalty must be finite and > 0 or None, got {self.merit_penalty}")
        if not self.constraint_tolerance > 0.0:
            raise ConfigError(f"MpcSettings.constraint_tolerance must be > 0, got {self.constraint_tolerance}")
