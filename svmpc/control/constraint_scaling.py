"""Row scaling of the MPC's inequality constraints (the conditioning knob of CSQP).

CSQP's ADMM QP converges slowly when constraint rows have very different
magnitudes.  Measured (stack-facts): an unscaled value-function row stalled the
QP near 1000 iterations; the value row x100 and obstacle rows x10 brought it to
about 25.  Here (Dubins, default cost) control rows x0.1 halved the QP
iterations of the baseline against x1 and x10 made them worse.  Each row g_i(x) in [lb_i, ub_i] is passed as s_i g_i in [s_i lb_i, s_i ub_i];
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

    obstacle: float = 10.0
    wall: float = 10.0
    speed: float = 1.0
    control: float = 0.1

    def __post_init__(self) -> None:
        for name in ("obstacle", "wall", "speed", "control"):
            if not getattr(self, name) > 0.0:
                raise ConfigError(f"ConstraintScaling.{name} must be > 0, got {getattr(self, name)}")
