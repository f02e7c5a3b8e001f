"""Row scaling of the MPC's inequality constraints (the conditioning knob of CSQP).

CSQP's ADMM QP converges slowly when constraint rows have very different
magnitudes.  Measured (stack-facts): an unscaled value-function row stalled the
QP near 1000 iterations; the value row x100 and obstacle rows x10 brought it to
about 25.  Measured here (Dubins, default cost, coarse HJ grid): control rows
x0.1 halved the baseline's QP iterations against x1 (x10 was worse); wall and
obstacle rows x1 beat x3 and x10 (h = 20 p95 4.3 vs 6.5 ms; h = 40 median QP
iterations 150 vs 463), so the defaults differ from stack-facts' x10.  Each row g_i(x) in [lb_i, ub_i] is passed as s_i g_i in [s_i lb_i, s_i ub_i];
violations are always reported back in unscaled units.  The value row's
scale (x100) is a controller setting (:class:`svmpc.control.settings.MpcSettings`),
as it is the same for every system.
"""

from __future__ import annotations

from dataclasses import dataclass

from svmpc.errors import ConfigError


@dataclass(frozen=True)
class ConstraintScaling:
    """Multipliers of each constraint family (all strictly positive)."""

    obstacle: float = 1.0
    wall: float = 1.0
    speed: float = 1.0
    control: float = 0.1

    def __post_init__(self) -> None:
        for name in ("obstacle", "wall", "speed", "control"):
            if not getattr(self, name) > 0.0:
                raise ConfigError(f"ConstraintScaling.{name} must be > 0, got {getattr(self, name)}")
