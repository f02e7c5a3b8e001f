"""Obstacles of an arm scenario as meshcat objects: sphere, box, capsule, cylinder, table plane.

Each obstacle is a plain dict (the form the arm scenarios hand to the replay):

* ``{"type": "sphere", "center": [x, y, z], "radius": r}``
* ``{"type": "box", "center": [...], "half_extents": [hx, hy, hz], "rotation": 3x3 nested lists}``
* ``{"type": "capsule", "start": [...], "end": [...], "radius": r}``
* ``{"type": "cylinder", "center": [...], "axis": unit [...], "radius": r, "half_length": h}``
* ``{"type": "plane", "normal": unit [...], "offset": c}``: failure is normal . p <= c; drawn as a
  large thin slab whose top face is the plane, on the failure side.

:func:`check_obstacles` refuses a malformed one in one line (:class:`ConfigError`);
:func:`obstacle_commands` lowers them to meshcat ``set_object``/``set_transform`` commands.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np
from meshcat import geometry as mg
from meshcat.commands import SetObject, SetTransform
from meshcat.path import Path as ScenePath

from svmpc.errors import ConfigError

OBSTACLE_KEYS: dict[str, frozenset[str]] = {
    "sphere": frozenset({"type", "center", "radius"}),
    "box": frozenset({"type", "center", "half_extents", "rotation"}),
    "capsule": frozenset({"type", "start", "end", "radius"}),
    "cylinder": frozenset({"type", "center", "axis", "radius", "half_length"}),
    "plane": frozenset({"type", "normal", "offset"}),
}
UNIT_TOLERANCE = 1e-6  # |norm - 1| allowed for unit vectors, |R^T R - I| for rotations
PLANE_SLAB_SIZE = 3.0  # m, side of the slab that draws a table plane
PLANE_SLAB_THICKNESS = 0.02  # m
OBSTACLE_COLOR = 0xD0453A
OBSTACLE_OPACITY = 0.55
PLANE_COLOR = 0x8C7B6B


def check_obstacles(obstacles: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Validated copies of the obstacle dicts (arrays as float numpy), or ConfigError in one line."""
    if isinstance(obstacles, (str, bytes, Mapping)) or not isinstance(obstacles, Sequence):
        raise ConfigError(f"replay: obstacles must be a list of dicts, got {type(obstacles).__name__}")
    return [_check_obstacle(item, f"replay: obstacle {index}") for index, item in enumerate(obstacles)]


def obstacle_commands(obstacles: Sequence[Mapping[str, Any]], root: ScenePath) -> list[dict[str, Any]]:
    """meshcat commands drawing each (validated) obstacle under ``root/<index>``."""
    commands: list[dict[str, Any]] = []
    for index, item in enumerate(check_obstacles(obstacles)):
        path = root.append(f"{index}_{item['type']}")
        for name, geometry, pose, material in _parts(item):
            part = path.append(name)
            commands.append(SetObject(geometry, material, part).lower())
            commands.append(SetTransform(pose, part).lower())
    return commands


def rotation_taking(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """A rotation matrix that maps the unit vector ``source`` onto the unit vector ``target``."""
    axis = np.cross(source, target)
    sine, cosine = float(np.linalg.norm(axis)), float(np.dot(source, target))
    if sine < 1e-12:
        if cosine > 0.0:
            return np.eye(3)
        helper = np.array([1.0, 0.0, 0.0]) if abs(source[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        axis = np.cross(source, helper)
        axis /= np.linalg.norm(axis)
        return 2.0 * np.outer(axis, axis) - np.eye(3)  # a half turn about an axis normal to source
    k = axis / sine
    skew = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + sine * skew + (1.0 - cosine) * skew @ skew


def pose_matrix(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """The 4x4 homogeneous transform of a rotation and a translation."""
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = rotation, translation
    return pose


def _parts(item: dict[str, Any]) -> list[tuple[str, Any, np.ndarray, Any]]:
    """(name, geometry, pose, material) of each meshcat object that draws one obstacle."""
    kind = item["type"]
    solid = mg.MeshLambertMaterial(color=OBSTACLE_COLOR, opacity=OBSTACLE_OPACITY, depthWrite=False)
    y_axis = np.array([0.0, 1.0, 0.0])  # three.js cylinders lie along y
    if kind == "sphere":
        return [("body", mg.Sphere(item["radius"]), pose_matrix(np.eye(3), item["center"]), solid)]
    if kind == "box":
        return [("body", mg.Box((2.0 * item["half_extents"]).tolist()), pose_matrix(item["rotation"], item["center"]),
                 solid)]
    if kind == "cylinder":
        turn = rotation_taking(y_axis, item["axis"])
        return [("body", mg.Cylinder(2.0 * item["half_length"], item["radius"]), pose_matrix(turn, item["center"]),
                 solid)]
    if kind == "capsule":
        start, end, radius = item["start"], item["end"], item["radius"]
        parts = [("start_cap", mg.Sphere(radius), pose_matrix(np.eye(3), start), solid),
                 ("end_cap", mg.Sphere(radius), pose_matrix(np.eye(3), end), solid)]
        length = float(np.linalg.norm(end - start))
        if length > 0.0:
            turn = rotation_taking(y_axis, (end - start) / length)
            parts.append(("body", mg.Cylinder(length, radius), pose_matrix(turn, 0.5 * (start + end)), solid))
        return parts
    normal, offset = item["normal"], item["offset"]
    turn = rotation_taking(np.array([0.0, 0.0, 1.0]), normal)
    centre = normal * (offset - 0.5 * PLANE_SLAB_THICKNESS)  # the slab's top face is the plane
    slab = mg.Box([PLANE_SLAB_SIZE, PLANE_SLAB_SIZE, PLANE_SLAB_THICKNESS])
    return [("body", slab, pose_matrix(turn, centre), mg.MeshLambertMaterial(color=PLANE_COLOR, opacity=0.8))]


def _check_obstacle(item: Any, where: str) -> dict[str, Any]:
    if not isinstance(item, Mapping):
        raise ConfigError(f"{where}: expected a dict, got {type(item).__name__}")
    kind = item.get("type")
    if kind not in OBSTACLE_KEYS:
        raise ConfigError(f"{where}: type must be one of {', '.join(OBSTACLE_KEYS)}, got {kind!r}")
    keys = set(item)
    if keys != OBSTACLE_KEYS[kind]:
        missing, extra = sorted(OBSTACLE_KEYS[kind] - keys), sorted(keys - OBSTACLE_KEYS[kind])
        detail = "; ".join(part for part in (f"missing {missing}" if missing else "",
                                             f"unknown {extra}" if extra else "") if part)
        raise ConfigError(f"{where} ({kind}): {detail}")
    where = f"{where} ({kind})"
    checked: dict[str, Any] = {"type": kind}
    for key in OBSTACLE_KEYS[kind] - {"type"}:
        if key in ("radius", "half_length", "offset"):
            checked[key] = _number(item[key], f"{where}.{key}", positive=key != "offset")
        elif key == "rotation":
            checked[key] = _rotation(item[key], f"{where}.{key}")
        else:
            vector = _array(item[key], (3,), f"{where}.{key}")
            if key in ("axis", "normal"):
                if abs(float(np.linalg.norm(vector)) - 1.0) > UNIT_TOLERANCE:
                    raise ConfigError(f"{where}.{key} must be a unit vector, has norm {np.linalg.norm(vector):.6g}")
                vector = vector / np.linalg.norm(vector)
            if key == "half_extents" and not np.all(vector > 0.0):
                raise ConfigError(f"{where}.half_extents must all be > 0, got {vector.tolist()}")
            checked[key] = vector
    return checked


def _number(value: Any, where: str, positive: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(f"{where} must be a number, got {type(value).__name__}")
    number = float(value)
    if not math.isfinite(number) or (positive and number <= 0.0):
        raise ConfigError(f"{where} must be {'> 0 and ' if positive else ''}finite, got {value!r}")
    return number


def _array(value: Any, shape: tuple[int, ...], where: str) -> np.ndarray:
    if isinstance(value, (str, bytes)):
        raise ConfigError(f"{where} must be numbers, got {type(value).__name__}")
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{where} must be numbers of shape {shape}") from None
    if array.shape != shape:
        raise ConfigError(f"{where} must have shape {shape}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ConfigError(f"{where} must be finite, got {array.tolist()}")
    return array


def _rotation(value: Any, where: str) -> np.ndarray:
    rotation = _array(value, (3, 3), where)
    if np.max(np.abs(rotation.T @ rotation - np.eye(3))) > UNIT_TOLERANCE or np.linalg.det(rotation) < 0.0:
        raise ConfigError(f"{where} must be a rotation matrix (orthonormal, determinant +1)")
    return rotation
