"""A URDF read as untrusted input: its size, links, inertials and mesh files checked before pinocchio parses it.

:func:`read_urdf` reads the file once (``stat``, then a read bounded by
``MAX_URDF_FILE_BYTES``), parses it with expat (entity declarations refused),
and checks what would otherwise surface later as a misleading error: more
links or joints than ``MAX_URDF_LINKS``, masses and inertias that are not
finite, negative, not positive semi-definite or absurdly large (the link is
named).  :meth:`UrdfText.check_meshes` resolves every mesh of the collision or
visual geometry as pinocchio does (``package://``, ``file://``, absolute and
relative paths against the package folders) and refuses, naming the URDF's
mesh filename and the package root, a mesh that is missing, outside the
package, not a regular file or bigger than ``MAX_MESH_FILE_BYTES`` (all of
them together: ``MAX_URDF_MESH_BYTES``).  Every failure is one ConfigError line.
"""

from __future__ import annotations

import math
import os
import xml.parsers.expat
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence
from xml.etree import ElementTree

import numpy as np

from svmpc.config.input_files import check_path_argument, decode_text, read_limited_bytes
from svmpc.config.limits import (
    MAX_LINK_INERTIA,
    MAX_LINK_MASS,
    MAX_MESH_FILE_BYTES,
    MAX_URDF_FILE_BYTES,
    MAX_URDF_LINKS,
    MAX_URDF_MESH_BYTES,
)
from svmpc.errors import ConfigError

GEOMETRY_KINDS = ("collision", "visual")


@dataclass(frozen=True)
class UrdfMesh:
    """One ``<mesh>`` of a link's collision or visual geometry, as the URDF writes it."""

    link: str
    kind: str  # "collision" or "visual"
    filename: str


@dataclass(frozen=True)
class UrdfText:
    """A checked URDF: its path, its text (what pinocchio is given) and its meshes."""

    path: str
    text: str
    link_count: int
    joint_count: int
    meshes: tuple[UrdfMesh, ...]

    @property
    def name(self) -> str:
        return os.path.basename(self.path)

    def check_meshes(self, kind: str, package_dirs: Sequence[str]) -> tuple[str, ...]:
        """The resolved files of the ``kind`` geometry's meshes, each checked (see the module docstring)."""
        roots = package_roots(self.path, package_dirs)
        shown = ", ".join(roots) or "(none)"
        files, total = [], 0
        for mesh in (m for m in self.meshes if m.kind == kind):
            where = f"cannot load the {kind} geometry of {self.name}: link '{mesh.link}' mesh '{mesh.filename:.200}'"
            resolved = resolve_mesh(mesh.filename, roots, where)
            if resolved is None:
                raise ConfigError(f"{where} is not found under the package root(s) {shown}")
            real = os.path.realpath(resolved)
            if not any(_is_within(real, root) for root in roots):
                raise ConfigError(f"{where} resolves to {real}, outside the robot's package root(s) {shown}")
            try:
                info = os.stat(real)
            except OSError as exc:
                raise ConfigError(f"{where}: cannot read {real} ({exc.strerror or type(exc).__name__})") from None
            if not os.path.isfile(real):
                raise ConfigError(f"{where} resolves to {real}, which is not a regular file")
            if info.st_size > MAX_MESH_FILE_BYTES:
                raise ConfigError(f"{where} ({real}) has {info.st_size:,} bytes, more than the "
                                  f"{MAX_MESH_FILE_BYTES:,} a mesh file may have")
            total += info.st_size
            if total > MAX_URDF_MESH_BYTES:
                raise ConfigError(f"URDF {self.name}: its {kind} meshes hold more than the "
                                  f"{MAX_URDF_MESH_BYTES:,} bytes a robot's meshes may have together")
            files.append(real)
        return tuple(files)


def package_roots(urdf_path: str, package_dirs: Sequence[str]) -> tuple[str, ...]:
    """The folders meshes may come from: the package folders (the URDF's own folder when none), resolved."""
    folders = [str(folder) for folder in package_dirs] or [os.path.dirname(os.path.abspath(urdf_path))]
    roots: list[str] = []
    for folder in folders:
        real = os.path.realpath(folder)
        if real not in roots:
            roots.append(real)
    return tuple(roots)


def _is_within(path: str, root: str) -> bool:
    try:
        return os.path.commonpath([path, root]) == root
    except ValueError:
        return False


def resolve_mesh(filename: str, roots: Sequence[str], where: str) -> str | None:
    """The file pinocchio loads for a mesh ``filename``: the first existing one under ``roots`` for
    ``package://`` and relative names, the path itself for ``file://`` and absolute ones; None if missing."""
    if not filename:
        raise ConfigError(f"{where}: empty mesh filename")
    scheme, separator, rest = filename.partition("://")
    if separator:
        if scheme in ("package", "model"):
            candidates = [os.path.join(root, rest) for root in roots]
        elif scheme == "file":
            candidates = [rest]
        else:
            raise ConfigError(f"{where}: scheme '{scheme}://' is not supported (package://, file:// or a path)")
    elif os.path.isabs(filename):
        candidates = [filename]
    else:
        candidates = [os.path.join(root, filename) for root in roots]
    for candidate in candidates:
        if os.path.exists(candidate):
            return candidate
    return None


def _parse_xml(text: str, where: str) -> ElementTree.Element:
    """The URDF's element tree; DTD entity declarations (and so entity expansion) are refused."""

    def refuse_entity(*_: Any) -> None:
        raise ConfigError(f"cannot load {where}: XML entity declarations are not allowed in a URDF")

    builder = ElementTree.TreeBuilder()
    parser = xml.parsers.expat.ParserCreate()
    parser.StartElementHandler = builder.start
    parser.EndElementHandler = builder.end
    parser.EntityDeclHandler = refuse_entity
    try:
        parser.Parse(text, True)
        return builder.close()
    except xml.parsers.expat.ExpatError as exc:
        raise ConfigError(f"cannot load {where}: not well-formed XML ({exc})") from None


def _number(element: ElementTree.Element, attribute: str, where: str) -> float | None:
    raw = element.get(attribute)
    if raw is None:
        return None
    try:
        return float(raw)
    except ValueError:
        raise ConfigError(f"{where}: {attribute}={raw!r:.40} is not a number") from None


def _check_inertial(link: ElementTree.Element, name: str, where: str) -> None:
    """A link's mass and inertia: finite, >= 0, at most MAX_LINK_MASS / MAX_LINK_INERTIA, inertia PSD."""
    inertial = link.find("inertial")
    if inertial is None:
        return
    w = f"{where}: link '{name}'"
    mass_tag = inertial.find("mass")
    mass = _number(mass_tag, "value", f"{w} mass") if mass_tag is not None else None
    if mass is not None:
        if not math.isfinite(mass) or mass < 0.0:
            raise ConfigError(f"{w} has mass {mass!r}; a mass must be finite and >= 0 kg")
        if mass > MAX_LINK_MASS:
            raise ConfigError(f"{w} has mass {mass:g} kg, more than the {MAX_LINK_MASS:g} kg a link may have")
    tag = inertial.find("inertia")
    if tag is None:
        return
    entries = {key: _number(tag, key, f"{w} inertia") or 0.0 for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    for key, value in entries.items():
        if not math.isfinite(value):
            raise ConfigError(f"{w} has inertia {key} = {value!r}; inertia entries must be finite")
        if abs(value) > MAX_LINK_INERTIA:
            raise ConfigError(f"{w} has inertia {key} = {value:g} kg m^2, beyond the +-{MAX_LINK_INERTIA:g} "
                              "a link may have")
    e = entries
    matrix = np.array([[e["ixx"], e["ixy"], e["ixz"]], [e["ixy"], e["iyy"], e["iyz"]], [e["ixz"], e["iyz"], e["izz"]]])
    lowest = float(np.linalg.eigvalsh(matrix)[0])
    if lowest < -1e-9 * max(1.0, float(np.abs(matrix).max())):
        raise ConfigError(f"{w} has an inertia matrix that is not positive semi-definite "
                          f"(smallest principal moment {lowest:.3g} kg m^2)")


def check_urdf_text(text: str, path: str) -> UrdfText:
    """The URDF ``text`` (read from ``path``) with its links, joints, inertials and meshes checked."""
    where = f"URDF {os.path.basename(path)}"
    root = _parse_xml(text, os.path.basename(path))
    if root.tag != "robot":
        raise ConfigError(f"{where}: the root element is <{root.tag:.40}>, not <robot>")
    links = root.findall("link")
    joints = root.findall("joint")
    for count, what in ((len(links), "links"), (len(joints), "joints")):
        if count > MAX_URDF_LINKS:
            raise ConfigError(f"{where}: {count:,} {what}, more than the {MAX_URDF_LINKS:,} a URDF may have")
    meshes = []
    for link in links:
        name = link.get("name") or "?"
        _check_inertial(link, name, where)
        for kind in GEOMETRY_KINDS:
            for element in link.findall(kind):
                for mesh in element.findall("geometry/mesh"):
                    meshes.append(UrdfMesh(name, kind, mesh.get("filename") or ""))
    return UrdfText(path, text, len(links), len(joints), tuple(meshes))


def read_urdf(path: Any) -> UrdfText:
    """Read and check the URDF at ``path`` (stat, bounded read, UTF-8, XML, limits), or ConfigError in one line."""
    path = check_path_argument(path, "URDF", ConfigError)
    if not os.path.isfile(path):  # a folder, a FIFO, a device: never opened
        if os.path.isdir(path):
            raise ConfigError(f"URDF path is a directory, not a file: {path}")
        if not os.path.exists(path):
            raise ConfigError(f"URDF not found: {path}")
        raise ConfigError(f"URDF {path} is not a regular file")
    payload = read_limited_bytes(Path(path), "URDF", MAX_URDF_FILE_BYTES, ConfigError)
    return check_urdf_text(decode_text(payload, f"URDF {path}", ConfigError), str(path))
