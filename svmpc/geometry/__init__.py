"""Planar failure geometry: exact signed distances (with gradients) to failure regions.

Importing this package does not import jax; only :class:`FunctionFailure`
(a user margin written in jax.numpy) imports it, when constructed.
"""

from svmpc.geometry.failure_geometry import CombinedFailure, FunctionFailure, PlanarFailureGeometry
from svmpc.geometry.planar_shapes import (
    SHAPE_KINDS,
    Arena,
    Box,
    ConvexPolygon,
    Disc,
    HalfPlane,
    PlanarShape,
    shape_from_table,
)

__all__ = [
    "SHAPE_KINDS",
    "Arena",
    "Box",
    "CombinedFailure",
    "ConvexPolygon",
    "Disc",
    "FunctionFailure",
    "HalfPlane",
    "PlanarFailureGeometry",
    "PlanarShape",
    "shape_from_table",
]
