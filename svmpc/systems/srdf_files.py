"""A robot's SRDF read as untrusted input: the link pairs its ``<disable_collisions>`` tags exempt.

MoveIt's setup assistant writes, for every link pair it finds adjacent, always in
contact ("Default") or never in contact over its samples ("Never"), a tag
``<disable_collisions link1="a" link2="b" reason="..."/>``; example-robot-data
ships such SRDFs for its arms (svmpc.systems.robot_descriptions).  The file is
read once (bounded by ``MAX_URDF_FILE_BYTES``), parsed with expat (entity
declarations refused, as for a URDF), and every failure is one ConfigError line.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from svmpc.config.input_files import check_path_argument, decode_text, read_limited_bytes
from svmpc.config.limits import MAX_URDF_FILE_BYTES, MAX_URDF_LINKS
from svmpc.errors import ConfigError
from svmpc.systems.urdf_files import _parse_xml

LinkPair = tuple[str, str]


def link_pair(a: str, b: str) -> LinkPair:
    """The pair of link names in sorted order (a pair has no direction)."""
    return (a, b) if a <= b else (b, a)


def read_srdf_disabled(path: Any) -> tuple[LinkPair, ...]:
    """The sorted, distinct link pairs the SRDF at ``path`` disables (each pair's names sorted)."""
    path = check_path_argument(path, "SRDF", ConfigError)
    if not os.path.isfile(path):
        raise ConfigError(f"SRDF not found or not a regular file: {path}")
    payload = read_limited_bytes(Path(path), "SRDF", MAX_URDF_FILE_BYTES, ConfigError)
    return srdf_disabled_pairs(decode_text(payload, f"SRDF {path}", ConfigError), os.path.basename(str(path)))


def srdf_disabled_pairs(text: str, where: str = "SRDF") -> tuple[LinkPair, ...]:
    """The link pairs an SRDF's text disables (see :func:`read_srdf_disabled`)."""
    root = _parse_xml(text, where)
    if root.tag != "robot":
        raise ConfigError(f"SRDF {where}: the root element is <{root.tag:.40}>, not <robot>")
    pairs: set[LinkPair] = set()
    tags = root.findall("disable_collisions")
    if len(tags) > MAX_URDF_LINKS**2 // 2:
        raise ConfigError(f"SRDF {where}: {len(tags):,} disable_collisions tags, more than a robot of "
                          f"{MAX_URDF_LINKS} links can have")
    for i, tag in enumerate(tags):
        a, b = tag.get("link1"), tag.get("link2")
        if not a or not b:
            raise ConfigError(f"SRDF {where}: disable_collisions tag {i} needs link1 and link2")
        if a != b:
            pairs.add(link_pair(a, b))
    return tuple(sorted(pairs))
