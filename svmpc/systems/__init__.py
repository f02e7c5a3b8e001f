"""Dynamics: control-affine systems in JAX, the built-ins, fixed-base arms from their URDF."""

from svmpc.systems.control_affine import ControlAffineSystem, SaturatedAxis
from svmpc.systems.double_integrator import DoubleIntegrator

__all__ = [
    "ControlAffineSystem",
    "DoubleIntegrator",
    "SaturatedAxis",
]
