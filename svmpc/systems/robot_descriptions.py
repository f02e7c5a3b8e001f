"""Robot descriptions shipped offline: a URDF, the folders its meshes resolve from, and where it came from.

Names resolve to URDFs that installed packages carry (nothing is downloaded):

* ``iiwa``: pybullet_data's ``kuka_iiwa/model.urdf`` (the paper's arm: the shipped
  scenarios svmpc/config/scenarios/kuka.toml and kuka_paper.toml).
* ``panda``, ``ur3``, ``ur5``, ``ur10``, ``xarm7``, ``kinova``, ``z1``:
  example-robot-data 5.0.0 (a dependency of crocoddyl; its files live under
  ``cmeel.prefix/share/example-robot-data/robots``, found with
  ``example_robot_data.getModelPath``).

Any other URDF is given by its path (:func:`resolve_urdf`).  Loading a URDF
(:func:`load_urdf_model`, :func:`load_collision_model`) reads it once, bounded
and checked (:mod:`svmpc.systems.urdf_files`: size, links, inertials, meshes),
and turns every failure into one ConfigError line; the parser's own console
output is swallowed.
"""

from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Iterator

import pinocchio as pin

from svmpc.errors import ConfigError
from svmpc.systems.urdf_files import UrdfText, package_roots, read_urdf


@dataclass(frozen=True)
class RobotDescription:
    """Where a robot's URDF lives and how its ``package://`` meshes resolve.

    ``tool_joints`` names joints that are not the arm's (gripper fingers); a
    caller usually locks them.  ``srdf_path`` is the package's SRDF (reference
    postures, disabled collision pairs) when it has one.
    """

    name: str
    urdf_path: str
    package_dirs: tuple[str, ...]
    source: str
    srdf_path: str | None = None
    tool_joints: tuple[str, ...] = ()


@dataclass(frozen=True)
class _ShippedRobot:
    package: str  # "pybullet_data" or "example-robot-data"
    relative_urdf: str
    relative_srdf: str | None = None
    tool_joints: tuple[str, ...] = ()


_EXAMPLE_ROBOT_DATA_VERSION = "5.0.0"
_SHIPPED: dict[str, _ShippedRobot] = {
    "iiwa": _ShippedRobot("pybullet_data", "kuka_iiwa/model.urdf"),
    "panda": _ShippedRobot("example-robot-data", "panda_description/urdf/panda.urdf",
                           "panda_description/srdf/panda.srdf", ("panda_finger_joint1", "panda_finger_joint2")),
    "ur3": _ShippedRobot("example-robot-data", "ur_description/urdf/ur3_robot.urdf"),
    "ur5": _ShippedRobot("example-robot-data", "ur_description/urdf/ur5_robot.urdf",
                         "ur_description/srdf/ur5.srdf"),
    "ur10": _ShippedRobot("example-robot-data", "ur_description/urdf/ur10_robot.urdf"),
    "xarm7": _ShippedRobot("example-robot-data", "xarm_description/urdf/xarm7.urdf",
                           "xarm_description/srdf/xarm7.srdf"),
    "kinova": _ShippedRobot("example-robot-data", "kinova_description/robots/kinova.urdf",
                            "kinova_description/srdf/kinova.srdf"),
    "z1": _ShippedRobot("example-robot-data", "z1_description/urdf/z1.urdf", "z1_description/srdf/z1.srdf",
                        ("jointGripper",)),
}


def available_robots() -> tuple[str, ...]:
    """Names :func:`robot_description` accepts, sorted."""
    return tuple(sorted(_SHIPPED))


def _pybullet_root() -> str:
    try:
        import pybullet_data
    except ImportError:
        raise ConfigError("robot 'iiwa' needs the 'pybullet' package (pip install pybullet==3.2.7)") from None
    return pybullet_data.getDataPath()


def _example_robot_data_root(relative_urdf: str) -> str:
    """The ``robots`` folder of example-robot-data that holds ``relative_urdf``."""
    try:
        import example_robot_data
    except ImportError:
        raise ConfigError(
            f"robots from example-robot-data need it installed (pip install example-robot-data=="
            f"{_EXAMPLE_ROBOT_DATA_VERSION} example-robot-data-loaders=={_EXAMPLE_ROBOT_DATA_VERSION})"
        ) from None
    try:
        return os.path.normpath(example_robot_data.getModelPath(relative_urdf))
    except OSError:
        raise ConfigError(f"example-robot-data has no {relative_urdf}") from None


def robot_description(name: str) -> RobotDescription:
    """The description of a robot shipped offline, or ConfigError listing the known names."""
    shipped = _SHIPPED.get(name) if isinstance(name, str) else None
    if shipped is None:
        raise ConfigError(f"unknown robot {name!r}; known robots: {', '.join(available_robots())}")
    if shipped.package == "pybullet_data":
        root = _pybullet_root()
        urdf = os.path.join(root, shipped.relative_urdf)
        package_dirs: tuple[str, ...] = (os.path.dirname(urdf),)
        source = "pybullet_data (pybullet 3.2.7)"
    else:
        root = _example_robot_data_root(shipped.relative_urdf)
        urdf = os.path.join(root, shipped.relative_urdf)
        # package://example-robot-data/robots/... resolves against the folder that holds example-robot-data/
        package_dirs = (os.path.dirname(os.path.dirname(root)),)
        source = f"example-robot-data {_EXAMPLE_ROBOT_DATA_VERSION}"
    if not os.path.isfile(urdf):
        raise ConfigError(f"robot {name!r}: URDF not found at {urdf}")
    srdf = os.path.join(root, shipped.relative_srdf) if shipped.relative_srdf else None
    if srdf is not None and not os.path.isfile(srdf):
        srdf = None
    return RobotDescription(name, urdf, package_dirs, source, srdf, shipped.tool_joints)


def resolve_urdf(name_or_path: str) -> RobotDescription:
    """A shipped robot by name, or a URDF file by path (meshes resolve from its folder and the one above)."""
    if not isinstance(name_or_path, str) or not name_or_path:
        raise ConfigError(f"robot: expected a robot name or a URDF path, got {name_or_path!r}")
    if name_or_path in _SHIPPED:
        return robot_description(name_or_path)
    looks_like_path = name_or_path.lower().endswith(".urdf") or os.sep in name_or_path or "/" in name_or_path
    if not looks_like_path and not os.path.exists(name_or_path):
        raise ConfigError(f"unknown robot {name_or_path!r}; known robots: {', '.join(available_robots())}"
                          " (or give a URDF path)")
    path = os.path.abspath(os.path.expanduser(name_or_path))
    if os.path.isdir(path):
        raise ConfigError(f"URDF path is a directory, not a file: {name_or_path}")
    if not os.path.isfile(path):
        raise ConfigError(f"URDF not found: {name_or_path}")
    if not os.access(path, os.R_OK):
        raise ConfigError(f"URDF not readable: {name_or_path}")
    folder = os.path.dirname(path)
    stem = os.path.splitext(os.path.basename(path))[0]
    return RobotDescription(stem, path, (folder, os.path.dirname(folder)), f"file {path}")


@contextmanager
def _quiet_stderr() -> Iterator[None]:
    """Swallow what C++ parsers print on file descriptor 2 (urdfdom prints its errors there)."""
    try:
        saved = os.dup(2)
    except OSError:  # no usable fd 2: nothing to silence
        yield
        return
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def load_urdf_file(path: str) -> pin.Model:
    """The fixed-base pinocchio model of the URDF at ``path``, or ConfigError in one line.

    The file is read once, bounded and checked (:func:`~svmpc.systems.urdf_files.read_urdf`), and
    pinocchio parses that text: it never opens the file itself.
    """
    return model_from_urdf_text(read_urdf(path))


def model_from_urdf_text(urdf: UrdfText) -> pin.Model:
    """The fixed-base pinocchio model of a checked URDF, or ConfigError in one line."""
    try:
        with _quiet_stderr():
            return pin.buildModelFromXML(urdf.text)
    except (ValueError, RuntimeError, OSError) as exc:
        raise ConfigError(f"cannot load URDF {urdf.path}: {_first_line(exc)}") from None


def geometry_from_urdf_text(urdf: UrdfText, model: pin.Model, kind: str,
                            package_dirs: tuple[str, ...] | list[str]) -> pin.GeometryModel:
    """The ``kind`` ("collision" or "visual") geometry of a checked URDF for ``model``, its meshes checked
    first (:meth:`~svmpc.systems.urdf_files.UrdfText.check_meshes`), or ConfigError in one line."""
    roots = package_roots(urdf.path, package_dirs)
    urdf.check_meshes(kind, roots)
    geometry_type = pin.COLLISION if kind == "collision" else pin.VISUAL
    try:
        with _quiet_stderr():
            return pin.buildGeomFromUrdfString(model, urdf.text, geometry_type, package_dirs=list(roots))
    except (ValueError, RuntimeError, OSError) as exc:
        raise ConfigError(f"cannot load the {kind} geometry of {urdf.path}: {_first_line(exc)}") from None


def load_urdf_model(description: RobotDescription) -> pin.Model:
    """The fixed-base pinocchio model of a robot description's URDF, or ConfigError in one line."""
    return load_urdf_file(description.urdf_path)


def load_collision_model(description: RobotDescription, model: pin.Model) -> pin.GeometryModel:
    """The URDF's collision geometry for ``model`` (meshes through coal), or ConfigError in one line."""
    return geometry_from_urdf_text(read_urdf(description.urdf_path), model, "collision", description.package_dirs)
