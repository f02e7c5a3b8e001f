"""Safety value functions: grid (HJ reachability), and their artifacts and queries."""

from svmpc.safety.value_function import SafetyValueFunction

__all__ = ["SafetyValueFunction"]
