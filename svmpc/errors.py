"""Errors that svmpc reports to its users as one clear line.

Every error a user can cause (bad configuration, a value function made for
another scenario, a NaN state, an infeasible request) is a subclass of
:class:`SvmpcError`; the command-line interface prints its message and exits
with a non-zero status instead of showing a traceback.
"""


class SvmpcError(Exception):
    """Base class of all user-facing svmpc errors."""


class ConfigError(SvmpcError):
    """A scenario or settings file is malformed or inconsistent."""


class EmptySafeSetError(ConfigError):
    """A grid value (or its failure margin) is negative at every node: no safe set on that grid."""


class ArtifactError(SvmpcError):
    """A saved artifact is missing, corrupt, or made for another scenario."""


class StateError(SvmpcError):
    """A state or control has the wrong size, is not finite, or lies outside the domain."""


class ConvergenceError(SvmpcError):
    """An iterative computation did not converge within its budget."""


class ExecutionError(SvmpcError):
    """A batch cannot run: the cluster engine is not installed or not reachable, or its workers kept dying."""
