"""Task costs of the Dubins MPC: r(x, u) on running nodes and phi(x) on the last node.

The cost is a plain value object; the action models read it at every call, so a
controller can swap the task between two MPC steps without touching the
constraints (see :meth:`svmpc.control.mpc_controller.MpcController.set_task`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from svmpc.errors import ConfigError


@dataclass(frozen=True)
class GoalDistanceCost:
    """Distance of (px, py) to ``goal``, smoothed near zero, plus control regularisation.

    r(x, u) = w_d (sqrt(d^2 + eps^2) - eps) + (w_u / 2) |u|^2 and
    phi(x) = w_T (sqrt(d^2 + eps^2) - eps), d = ||(px, py) - goal||.

    The smoothing ``eps`` (default 0.05 m) makes the cost twice differentiable at
    the goal (the plain distance has an undefined gradient there); away from the
    goal it differs from d by less than eps.  The control weight w_u keeps Luu
    positive definite so the QP is well posed.  Defaults w_d = w_T = 10,
    w_u = 0.1: the ratio w_u / w_d = 0.01 is small because over a 0.1-0.4 s
    plan the distance is only weakly sensitive to the controls (about
    dt^2 h^2 / 2 per unit of acceleration) and a larger ratio makes the car
    crawl; the overall scale 10 was measured to keep CSQP's QP near 25-50
    iterations per step where w_d = 1, w_u = 0.01 stalled it at its limit.

    ``heading_weight`` w_h (default 0: the paper's cost) adds, on every node,
    w_h (sqrt(d^2 + eps^2) + (cos theta, sin theta) . (p - goal)), which is
    about d (1 - cos(theta - bearing)): how far the goal is from straight
    ahead, in metres, smooth at the goal.  A short-horizon MPC on the plain
    distance cannot turn a slow car that faces away from the goal (turning
    does not move it within the horizon, so the plan parks); this term gives
    the turn a gradient.  Its Hessian is passed as a positive semi-definite
    approximation (the theta-theta curvature clipped at 0), as SQP needs.

    ``stop_weight`` w_s (default 0) asks to arrive at rest: every node, the
    last included, adds w_s max(0, |v| - v_ref(d))^2, |v| the speed (the norm
    of the system's velocity axes), with the braking profile
    v_ref(d) = sqrt(2 a s + c^2) - c, s = sqrt(d^2 + eps^2) - eps,
    a = ``stop_deceleration`` and c = ``stop_blend_speed``: the speed from
    which the robot stops at the goal decelerating at about a (c makes the
    profile linear, slope a / c, in the last few millimetres, so it is
    smooth).  The term is exactly zero wherever the robot is slower than the
    profile, so far from the goal it never fights the distance term; it is
    passed to the QP in Gauss-Newton form (a PSD Hessian).
    """

    goal: tuple[float, float]
    smoothing: float = 0.05
    distance_weight: float = 10.0
    terminal_weight: float = 10.0
    control_weight: float = 0.1
    heading_weight: float = 0.0
    stop_weight: float = 0.0
    stop_deceleration: float = 1.0
    stop_blend_speed: float = 0.1

    def __post_init__(self) -> None:
        if len(self.goal) != 2 or not all(math.isfinite(g) for g in self.goal):
            raise ConfigError(f"GoalDistanceCost.goal: expected 2 finite numbers, got {self.goal!r}")
        if not self.smoothing > 0.0:
            raise ConfigError(f"GoalDistanceCost.smoothing must be > 0, got {self.smoothing}")
        if not self.control_weight > 0.0:
            raise ConfigError(f"GoalDistanceCost.control_weight must be > 0, got {self.control_weight}")
        if self.distance_weight < 0.0 or self.terminal_weight < 0.0 or self.heading_weight < 0.0:
            raise ConfigError("GoalDistanceCost: distance, terminal and heading weights must be >= 0")
        if not (self.stop_weight >= 0.0 and math.isfinite(self.stop_weight)):
            raise ConfigError(f"GoalDistanceCost.stop_weight must be finite and >= 0, got {self.stop_weight}")
        for name in ("stop_deceleration", "stop_blend_speed"):
            value = getattr(self, name)
            if not (value > 0.0 and math.isfinite(value)):
                raise ConfigError(f"GoalDistanceCost.{name} must be finite and > 0, got {value}")

    def stop_residual(self, ex: float, ey: float, speed: float) -> tuple[float, float, float, float]:
        """r = speed - v_ref(d) at the offset (ex, ey) from the goal, and dr/dex, dr/dey, dr/dspeed.

        The stop term is w_s max(0, r)^2.
        """
        eps = self.smoothing
        root = math.sqrt(ex * ex + ey * ey + eps * eps)
        a, c = self.stop_deceleration, self.stop_blend_speed
        inner = math.sqrt(2.0 * a * (root - eps) + c * c)
        slope = a / (inner * root)  # dv_ref/ds * ds/d|e| / |e|
        return speed - (inner - c), -slope * ex, -slope * ey, 1.0
