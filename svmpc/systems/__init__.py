"""Dynamics and failure sets (lowest layer above configuration)."""

from svmpc.systems.control_affine import ControlAffineSystem, SaturatedAxis
from svmpc.systems.double_integrator import DoubleIntegrator
from svmpc.systems.dubins_car import DubinsCar
from svmpc.systems.planar_failure_set import PlanarFailureSet

__all__ = [
    "ControlAffineSystem",
    "DoubleIntegrator",
    "DubinsCar",
    "PlanarFailureSet",
    "SaturatedAxis",
]
