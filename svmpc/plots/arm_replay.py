"""A self-contained 3-D HTML replay of an arm trial, in meshcat's viewer (no server, no network).

:func:`write_arm_replay` draws the robot from its visual meshes (the URDF's
.stl/.obj/.dae files, read and embedded whole), posed at every control step by
pinocchio's forward kinematics (``pin.updateGeometryPlacements``); the
collision spheres (translucent) at their world centres; the obstacles
(:mod:`svmpc.plots.replay_obstacles`); and the end-effector plan of each step as
a polyline shown during that step only.  Every moving object gets one keyframe
per control step in one animation clip, which meshcat's own "Animations" panel
plays, pauses and scrubs.  The page is written atomically with the viewer's
JavaScript inlined (:mod:`svmpc.plots.meshcat_page`): open it from disk in any
browser with WebGL.
"""

from __future__ import annotations

import base64
import math
import re
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pinocchio as pin
import umsgpack
from meshcat import geometry as mg
from meshcat.animation import Animation, AnimationClip, AnimationTrack
from meshcat.commands import SetAnimation, SetObject, SetProperty, SetTransform
from meshcat.path import Path as ScenePath

from svmpc.errors import ConfigError, StateError
from svmpc.plots.meshcat_page import write_page
from svmpc.plots.replay_obstacles import check_obstacles, obstacle_commands, pose_matrix
from svmpc.systems.state_arrays import as_real_array

MAX_REPLAY_FRAMES = 20_000  # keyframes per object; beyond this the page grows past ~100 MB
MAX_TITLE_LENGTH = 200
MESH_FORMATS = (".stl", ".obj", ".dae")
ROOT = ScenePath(("meshcat",))
ROBOT_PATH, SPHERES_PATH, OBSTACLES_PATH, PLANS_PATH = (ROOT.append(name) for name in
                                                        ("robot", "spheres", "obstacles", "plans"))
SPHERE_COLOR, SPHERE_OPACITY = 0x2E9E5B, 0.35
POINT_SPHERE_RADIUS = 0.01  # m: a sphere of radius 0 (the end-effector point) drawn as a small marker
PLAN_COLOR = 0xF08C00
PLAN_DOT_SIZE = 0.012  # m
CAMERA_DIRECTION = np.array([-1.5, -0.9, 1.5])  # world offset of the camera, in robot reaches


def write_arm_replay(
    path: str | Path,
    model: pin.Model,
    visual_model: pin.GeometryModel,
    configurations: np.ndarray,
    time_step: float,
    spheres: tuple[np.ndarray, np.ndarray] | None = None,
    obstacles: Sequence[dict] = (),
    plans: np.ndarray | None = None,
    title: str = "svmpc arm replay",
    camera_position: Sequence[float] | None = None,
) -> Path:
    """Write the replay page of a trial to ``path`` (atomically) and return the path.

    ``configurations`` (T, nq) are the joint positions at each control step,
    ``time_step`` the control period (s); ``spheres`` the collision spheres'
    world centres (T, m, 3) and radii (m,); ``obstacles`` the scenario's obstacle
    dicts (see :mod:`svmpc.plots.replay_obstacles`); ``plans`` (T, h+1, 3) the
    end-effector plan at each step (a step whose rows are all NaN has none);
    ``camera_position`` the camera's world position (it looks at the base; default: a
    three-quarter view scaled to the robot's reach).
    Bad input is one line: :class:`StateError` for the arrays, :class:`ConfigError`
    for the rest.
    """
    if not isinstance(model, pin.Model):
        raise ConfigError(f"replay: model must be a pinocchio Model, got {type(model).__name__}")
    if not isinstance(visual_model, pin.GeometryModel):
        raise ConfigError(f"replay: visual_model must be a pinocchio GeometryModel, got {type(visual_model).__name__}")
    q = check_configurations(configurations, model.nq)
    dt = _check_time_step(time_step)
    centres, radii = check_spheres(spheres, len(q))
    plan_points = check_plans(plans, len(q))
    checked_obstacles = check_obstacles(obstacles)
    if not isinstance(title, str) or len(title) > MAX_TITLE_LENGTH:
        raise ConfigError(f"replay: title must be a string of at most {MAX_TITLE_LENGTH} characters")
    _check_visual_model(model, visual_model)
    camera = None if camera_position is None else _check_camera(camera_position)

    placements = geometry_placements(model, visual_model, q)
    commands: list[dict[str, Any]] = []
    clips: dict[ScenePath, AnimationClip] = {}
    for index, geometry in enumerate(visual_model.geometryObjects):
        node = ROBOT_PATH.append(_node_name(index, geometry.name))
        commands.extend(visual_commands(geometry, node))
        commands.append(SetTransform(placements[0, index], node).lower())
        clips[node] = pose_clip(placements[:, index], dt)
    if centres is not None:
        for j, radius in enumerate(radii):
            node = SPHERES_PATH.append(f"sphere_{j}")
            material = mg.MeshLambertMaterial(color=SPHERE_COLOR, opacity=SPHERE_OPACITY, depthWrite=False)
            commands.append(SetObject(mg.Sphere(float(radius) or POINT_SPHERE_RADIUS), material, node).lower())
            commands.append(SetTransform(pose_matrix(np.eye(3), centres[0, j]), node).lower())
            clips[node] = _clip({"position": ("vector3", centres[:, j].tolist())}, dt)
    commands.extend(obstacle_commands(checked_obstacles, OBSTACLES_PATH))
    if plan_points is not None:
        for k, plan in enumerate(plan_points):
            if np.all(np.isnan(plan)):
                continue
            node = PLANS_PATH.append(f"step_{k}")
            commands.extend(plan_commands(plan, node))
            commands.append(SetProperty("visible", k == 0, node).lower())
            clips[node] = visible_clip(k, len(q), dt)
    commands.extend(camera_commands(placements[0], camera))
    commands.append(SetAnimation(Animation(clips), play=True, repetitions=1).lower())
    caption = f"{len(q)} steps of {dt:g} s: Animations (right) plays, pauses and scrubs; #t=0.3 in the URL opens at 0.3 s"
    return write_page(path, commands, title, caption)


# -- input checks -------------------------------------------------------------
def check_configurations(configurations: Any, nq: int) -> np.ndarray:
    """(T, nq) finite joint positions with 1 <= T <= MAX_REPLAY_FRAMES, else StateError."""
    q = as_real_array(configurations, (None, nq), "replay configuration array")
    if len(q) == 0:
        raise StateError("replay: configurations hold no step (T = 0)")
    if len(q) > MAX_REPLAY_FRAMES:
        raise StateError(f"replay: {len(q)} steps, at most {MAX_REPLAY_FRAMES} fit in one page")
    _check_finite(q, "configurations")
    return q


def check_spheres(spheres: Any, steps: int) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(centres (T, m, 3), radii (m,) >= 0), both finite, or (None, None); else StateError."""
    if spheres is None:
        return None, None
    if not isinstance(spheres, (tuple, list)) or len(spheres) != 2:
        raise StateError("replay: spheres must be a pair (centres (T, m, 3), radii (m,))")
    centres = as_real_array(spheres[0], (steps, None, 3), "sphere-centre array")
    radii = as_real_array(spheres[1], (centres.shape[1],), "sphere-radius array")
    _check_finite(centres, "sphere centres")
    _check_finite(radii, "sphere radii")
    if np.any(radii < 0.0):
        raise StateError(f"replay: sphere radii must be >= 0, got {float(np.min(radii)):g}")
    return centres, radii


def check_plans(plans: Any, steps: int) -> np.ndarray | None:
    """(T, h+1, 3) plan points, finite except steps that are all NaN (no plan), or None; else StateError."""
    if plans is None:
        return None
    points = as_real_array(plans, (steps, None, 3), "plan array")
    if points.shape[1] == 0:
        raise StateError("replay: plans must hold at least one point per step")
    missing = np.all(np.isnan(points), axis=(1, 2))
    _check_finite(points[~missing], "plans")
    return points


def _check_time_step(time_step: Any) -> float:
    if isinstance(time_step, bool) or not isinstance(time_step, (int, float, np.integer, np.floating)):
        raise ConfigError(f"replay: time_step must be a number, got {type(time_step).__name__}")
    if not (math.isfinite(float(time_step)) and time_step > 0.0):
        raise ConfigError(f"replay: time_step must be finite and > 0, got {time_step!r}")
    return float(time_step)


def _check_camera(position: Any) -> np.ndarray:
    camera = as_real_array(position, (3,), "camera position")
    if not np.all(np.isfinite(camera)) or np.linalg.norm(camera) == 0.0:
        raise StateError("replay: camera_position must be finite and away from the origin (the view's target)")
    return camera


def _check_finite(array: np.ndarray, what: str) -> None:
    if not np.all(np.isfinite(array)):
        bad = np.argwhere(~np.isfinite(array))[0]
        raise StateError(f"replay: {what} are not finite (first at index {tuple(int(i) for i in bad)})")


def _check_visual_model(model: pin.Model, visual_model: pin.GeometryModel) -> None:
    for geometry in visual_model.geometryObjects:
        if geometry.parentJoint >= model.njoints:
            raise ConfigError(f"replay: visual geometry {geometry.name!r} hangs on joint {geometry.parentJoint}, "
                              f"the model has {model.njoints} (build both from the same reduced model)")


# -- the robot ------------------------------------------------------------------
def geometry_placements(model: pin.Model, visual_model: pin.GeometryModel, q: np.ndarray) -> np.ndarray:
    """(T, ngeoms, 4, 4) world placements of every visual geometry at each configuration."""
    data, geometry_data = model.createData(), visual_model.createData()
    placements = np.empty((len(q), visual_model.ngeoms, 4, 4))
    for k, qk in enumerate(q):
        pin.forwardKinematics(model, data, qk)
        pin.updateGeometryPlacements(model, data, visual_model, geometry_data)
        for index in range(visual_model.ngeoms):
            placements[k, index] = geometry_data.oMg[index].homogeneous
    return placements


def visual_commands(geometry: pin.GeometryObject, node: ScenePath) -> list[dict[str, Any]]:
    """set_object (the mesh file's bytes, or the primitive) and its intrinsic transform (scale, axis)."""
    rgba = np.asarray(geometry.meshColor, dtype=float)
    material = mg.MeshPhongMaterial(color=_rgb(rgba), opacity=float(rgba[3]))
    primitive = _primitive(geometry.geometry)
    if primitive is not None:
        shape, intrinsic = primitive
        return [SetObject(shape, material, node).lower(), SetTransform(intrinsic, node.append("<object>")).lower()]
    mesh_path = Path(geometry.meshPath)
    suffix = mesh_path.suffix.lower()
    if suffix not in MESH_FORMATS:
        raise ConfigError(f"replay: visual geometry {geometry.name!r}: cannot draw {mesh_path.name or 'it'} "
                          f"(meshes must be {', '.join(MESH_FORMATS)})")
    try:
        contents = mesh_path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"replay: cannot read mesh {mesh_path}: {exc.strerror or exc}") from None
    scale = np.diag(np.append(np.asarray(geometry.meshScale, dtype=float), 1.0))
    if suffix == ".dae":
        command = dae_object_command(contents, mesh_path.parent, node)
    else:
        data: Any = umsgpack.Ext(0x12, contents) if suffix == ".stl" else _text(contents)  # 0x12: Uint8Array
        command = SetObject(MeshFile(data, suffix[1:]), material, node).lower()
    return [command, SetTransform(scale, node.append("<object>")).lower()]


class MeshFile(mg.Geometry):
    """A mesh file's contents as meshcat's ``_meshfile_geometry`` (parsed by three.js's loaders in the page)."""

    def __init__(self, contents: Any, mesh_format: str) -> None:
        super().__init__()
        self.contents, self.mesh_format = contents, mesh_format

    def lower(self, object_data: Any) -> dict[str, Any]:
        """The geometry's JSON, as meshcat's viewer reads it."""
        return {"uuid": self.uuid, "type": "_meshfile_geometry", "format": self.mesh_format, "data": self.contents}


def dae_object_command(contents: bytes, folder: Path, node: ScenePath) -> dict[str, Any]:
    """A Collada mesh as meshcat's ``_meshfile_object`` (its own materials kept; textures as data URIs)."""
    text = _text(contents)
    resources = {}
    images = re.search(r"<library_images>(.*?)</library_images>", text, re.S)
    for name in re.findall(r"<init_from>\s*([^<]+?)\s*</init_from>", images.group(1) if images else ""):
        image = (folder / name).resolve()
        if image.is_file():
            kind = "jpeg" if image.suffix.lower() in (".jpg", ".jpeg") else "png"
            resources[name] = f"data:image/{kind};base64," + base64.b64encode(image.read_bytes()).decode("ascii")
    return {
        "type": "set_object",
        "path": node.lower(),
        "object": {
            "metadata": {"version": 4.5, "type": "Object"},
            "geometries": [],
            "materials": [],
            "object": {"uuid": mg.Geometry().uuid, "type": "_meshfile_object", "format": "dae", "data": text,
                       "resources": resources},
        },
    }


def pose_clip(placements: np.ndarray, time_step: float) -> AnimationClip:
    """Position and quaternion keyframes (one per step) of a rigid object's (T, 4, 4) placements."""
    positions = placements[:, :3, 3].tolist()
    quaternions = [pin.Quaternion(rotation).coeffs().tolist() for rotation in placements[:, :3, :3]]  # x, y, z, w
    return _clip({"position": ("vector3", positions), "quaternion": ("quaternion", quaternions)}, time_step)


def plan_commands(plan: np.ndarray, node: ScenePath) -> list[dict[str, Any]]:
    """One step's plan (h+1, 3) as a polyline with a dot at each knot, drawn over the robot (no depth test)."""
    points = plan.T.astype(np.float32)
    line = mg.Line(mg.PointsGeometry(points), mg.LineBasicMaterial(color=PLAN_COLOR, depthTest=False))
    dots = mg.Points(mg.PointsGeometry(points), mg.PointsMaterial(size=PLAN_DOT_SIZE, color=PLAN_COLOR))
    return [SetObject(line, path=node.append("line")).lower(), SetObject(dots, path=node.append("knots")).lower()]


def visible_clip(step: int, steps: int, time_step: float) -> AnimationClip:
    """A boolean ``visible`` track: shown during ``step`` only (discrete keys at its edges)."""
    frames = sorted({frame for frame in (0, step, step + 1) if frame < steps})
    values = [frame == step for frame in frames]
    track = AnimationTrack("visible", "boolean", frames=frames, values=values)
    return AnimationClip(tracks={"visible": track}, fps=1.0 / time_step)


def camera_commands(first_placements: np.ndarray, position: np.ndarray | None = None) -> list[dict[str, Any]]:
    """Place meshcat's default camera at ``position`` (world), else a three-quarter view of the first frame.

    The viewer's orbit controls look at the world origin (the robot's base); the default position
    is :data:`CAMERA_DIRECTION` scaled by the robot's reach.
    """
    if position is None:
        origins = first_placements[:, :3, 3]
        reach = max(float(np.max(np.linalg.norm(origins, axis=1))) if len(origins) else 0.0, 0.3)
        position = reach * CAMERA_DIRECTION
    x, y, z = position
    # the camera hangs in a y-up frame ("rotated", +90 deg about x): world (x, y, z) is (x, z, -y) there
    return [SetProperty("position", [float(x), float(z), float(-y)],
                        ScenePath(("Cameras", "default", "rotated", "<object>"))).lower()]


def _clip(tracks: dict[str, tuple[str, list]], time_step: float) -> AnimationClip:
    frames = list(range(len(next(iter(tracks.values()))[1])))
    return AnimationClip(tracks={name: AnimationTrack(name, kind, frames=frames, values=values)
                                 for name, (kind, values) in tracks.items()}, fps=1.0 / time_step)


def _primitive(shape: Any) -> tuple[Any, np.ndarray] | None:
    """A coal primitive (URDF box, sphere, cylinder, capsule) as a meshcat geometry and its intrinsic pose."""
    try:
        import coal
    except ImportError:  # pinocchio built without coal: only mesh files
        return None
    z_along_y = np.eye(4)
    z_along_y[:3, :3] = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]  # three.js y axis onto coal's z
    if isinstance(shape, coal.Box):
        return mg.Box((2.0 * np.asarray(shape.halfSide)).tolist()), np.eye(4)
    if isinstance(shape, coal.Sphere):
        return mg.Sphere(float(shape.radius)), np.eye(4)
    if isinstance(shape, coal.Cylinder):
        return mg.Cylinder(2.0 * float(shape.halfLength), float(shape.radius)), z_along_y
    if isinstance(shape, coal.Capsule):  # drawn as its cylinder: a capsule's caps add little to a link's look
        return mg.Cylinder(2.0 * float(shape.halfLength + shape.radius), float(shape.radius)), z_along_y
    return None


def _rgb(rgba: np.ndarray) -> int:
    red, green, blue = (int(round(255 * min(max(c, 0.0), 1.0))) for c in rgba[:3])
    return (red << 16) | (green << 8) | blue


def _text(contents: bytes) -> str:
    """A text mesh file's contents (UTF-8, else Latin-1, which decodes any bytes)."""
    try:
        return contents.decode("utf-8")
    except UnicodeDecodeError:
        return contents.decode("latin-1")


def _node_name(index: int, name: str) -> str:
    return f"{index}_" + re.sub(r"[^A-Za-z0-9_.-]", "_", name)
