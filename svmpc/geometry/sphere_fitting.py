"""Cover a point cloud (one collision object's surface) with a few spheres along its principal axis.

The cloud is cut into ``count`` slabs of equal length along its principal
axis (the leading eigenvector of its covariance, PCA); each slab gets the
smallest enclosing sphere of its points found by Badoiu-Clarkson iterations,
then grown to the farthest point, so every point of the cloud lies in some
sphere (coverage is exact by construction).  :func:`slab_count` picks the
count from the aspect ratio: length along the axis over the largest
cross-section width.
"""

from __future__ import annotations

import math

import numpy as np

BADOIU_CLARKSON_ITERATIONS = 200  # radius within ~R / sqrt(iterations) of the minimum before growing to cover


def principal_frame(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(mean, 3x3 matrix whose columns are the principal axes, largest variance first)."""
    mean = points.mean(axis=0)
    centred = points - mean
    _, vectors = np.linalg.eigh(centred.T @ centred)
    return mean, vectors[:, ::-1]


def aspect_ratio(points: np.ndarray) -> float:
    """Extent along the principal axis over the largest extent across it (>= 0; 0 for a single point)."""
    mean, axes = principal_frame(points)
    local = (points - mean) @ axes
    extent = local.max(axis=0) - local.min(axis=0)
    width = max(extent[1], extent[2])
    return float(extent[0] / width) if width > 0.0 else (math.inf if extent[0] > 0.0 else 0.0)


def slab_count(points: np.ndarray, spheres_per_aspect: float, max_count: int) -> int:
    """ceil(spheres_per_aspect * aspect ratio), between 1 and ``max_count``."""
    aspect = aspect_ratio(points)
    wanted = math.ceil(spheres_per_aspect * aspect - 1e-9) if math.isfinite(aspect) else max_count
    return int(min(max(wanted, 1), max_count))


def enclosing_sphere(points: np.ndarray) -> tuple[np.ndarray, float]:
    """A small sphere holding every point: Badoiu-Clarkson from the box centre, radius to the farthest point."""
    centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
    for k in range(1, BADOIU_CLARKSON_ITERATIONS + 1):
        far = points[np.argmax(np.einsum("ij,ij->i", points - centre, points - centre))]
        centre = centre + (far - centre) / (k + 1)
    best = 0.5 * (points.min(axis=0) + points.max(axis=0))
    radius = float(np.sqrt(np.einsum("ij,ij->i", points - centre, points - centre).max()))
    box_radius = float(np.sqrt(np.einsum("ij,ij->i", points - best, points - best).max()))
    return (centre, radius) if radius <= box_radius else (best, box_radius)


def slab_spheres(points: np.ndarray, count: int) -> list[tuple[np.ndarray, float]]:
    """Spheres (centre, radius) covering ``points``: one per non-empty slab along the principal axis."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    if points.shape[0] == 0:
        return []
    mean, axes = principal_frame(points)
    t = (points - mean) @ axes[:, 0]
    edges = np.linspace(t.min(), t.max(), count + 1)
    slab = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, count - 1)
    spheres = []
    for k in range(count):
        members = points[slab == k]
        if members.shape[0]:
            spheres.append(enclosing_sphere(members))
    return spheres
