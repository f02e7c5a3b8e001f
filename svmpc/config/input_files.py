"""Reading untrusted input files: size, encoding, syntax and nesting checked, one error line each.

Every text format svmpc reads (scenario TOML, task JSON/TOML, the JSON records
of learned values) goes through these functions, which raise only the error
class the caller names (a subclass of :class:`~svmpc.errors.SvmpcError`):
never ``UnicodeDecodeError``, ``RecursionError`` or the int-digit
``ValueError`` of the standard parsers.
"""

from __future__ import annotations

import json
import os
import tomllib
from pathlib import Path
from typing import Any

from svmpc.config.limits import MAX_NESTING_DEPTH
from svmpc.errors import SvmpcError

_WIDE_BOMS = {b"\xff\xfe\x00\x00": "UTF-32", b"\x00\x00\xfe\xff": "UTF-32", b"\xff\xfe": "UTF-16",
              b"\xfe\xff": "UTF-16"}


def check_path_argument(path: Any, what: str, error: type[SvmpcError]) -> Path:
    """``path`` as a Path, or ``error`` when it is not a str or os.PathLike (None, a number...)."""
    if isinstance(path, bool) or not isinstance(path, (str, os.PathLike)):
        raise error(f"{what}: expected a file path, got {type(path).__name__} {path!r:.60}")
    if isinstance(path, str) and not path:
        raise error(f"{what}: expected a file path, got an empty string")
    return Path(path)


def read_limited_bytes(path: Path, what: str, max_bytes: int, error: type[SvmpcError]) -> bytes:
    """The bytes of a regular file of at most ``max_bytes``; ``error`` with one line otherwise."""
    try:
        size = os.stat(path).st_size
    except FileNotFoundError:
        raise error(f"{what} not found: {path}") from None
    except OSError as exc:
        raise error(f"{what} {path}: cannot read it ({exc.strerror or type(exc).__name__})") from None
    if path.is_dir():
        raise error(f"{what} path is a directory, not a file: {path}")
    if size > max_bytes:
        raise error(f"{what} {path}: {size:,} bytes, more than the {max_bytes:,} allowed")
    try:
        with open(path, "rb") as handle:
            payload = handle.read(max_bytes + 1)
    except OSError as exc:
        raise error(f"{what} {path}: cannot read it ({exc.strerror or type(exc).__name__})") from None
    if len(payload) > max_bytes:  # a special file or one that grew
        raise error(f"{what} {path}: more than the {max_bytes:,} bytes allowed")
    return payload


def decode_text(payload: bytes, where: str, error: type[SvmpcError]) -> str:
    """UTF-8 text (a leading BOM dropped); binary, UTF-16/32 or invalid bytes give one ``error`` line."""
    for bom, name in _WIDE_BOMS.items():
        if payload.startswith(bom):
            raise error(f"{where}: the file is {name}-encoded; save it as UTF-8")
    if b"\x00" in payload:
        raise error(f"{where}: the file holds NUL bytes (binary or UTF-16 data, not UTF-8 text)")
    try:
        return payload.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(f"{where}: not UTF-8 text (invalid byte 0x{payload[exc.start]:02x} at offset {exc.start})") \
            from None


def read_text_file(path: Any, what: str, max_bytes: int, error: type[SvmpcError]) -> str:
    """Size-limited, UTF-8-decoded text of the file at ``path``."""
    path = check_path_argument(path, what, error)
    return decode_text(read_limited_bytes(path, what, max_bytes, error), str(path), error)


def check_nesting(data: Any, where: str, error: type[SvmpcError], max_depth: int = MAX_NESTING_DEPTH) -> Any:
    """``data`` if its tables and arrays nest at most ``max_depth`` deep (checked without recursion)."""
    pending = [(data, 1)]
    while pending:
        item, depth = pending.pop()
        if isinstance(item, dict):
            children = item.values()
        elif isinstance(item, list):
            children = item
        else:
            continue
        if depth > max_depth:
            raise error(f"{where}: nested too deeply (more than {max_depth} levels)")
        pending.extend((child, depth + 1) for child in children)
    return data


def parse_toml_text(text: str, where: str, error: type[SvmpcError]) -> dict[str, Any]:
    """Parse TOML; syntax errors, huge integers and deep nesting give one ``error`` line."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{where}: invalid TOML: {' '.join(str(exc).split())}") from None
    except RecursionError:
        raise error(f"{where}: nested too deeply (more than {MAX_NESTING_DEPTH} levels)") from None
    except ValueError as exc:  # an integer beyond Python's int-digit limit
        raise error(f"{where}: invalid TOML: {' '.join(str(exc).split())[:120]}") from None
    return check_nesting(data, where, error)


def parse_json_text(text: str, where: str, error: type[SvmpcError], strict: bool = False) -> Any:
    """Parse JSON; syntax errors, huge integers and deep nesting give one ``error`` line.

    ``strict`` also refuses NaN/Infinity and duplicate keys.
    """

    def refuse_constant(name: str) -> Any:
        raise error(f"{where}: JSON constant {name} is not allowed (numbers must be finite)")

    def refuse_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
        data: dict[str, Any] = {}
        for key, value in pairs:
            if key in data:
                raise error(f"{where}: duplicate field {key!r:.60}")
            data[key] = value
        return data

    options = {"parse_constant": refuse_constant, "object_pairs_hook": refuse_duplicates} if strict else {}
    try:
        data = json.loads(text, **options)
    except json.JSONDecodeError as exc:
        raise error(f"{where}: not valid JSON ({exc.msg} at line {exc.lineno} column {exc.colno})") from None
    except RecursionError:
        raise error(f"{where}: nested too deeply (more than {MAX_NESTING_DEPTH} levels)") from None
    except ValueError as exc:  # an integer beyond Python's int-digit limit
        raise error(f"{where}: not valid JSON ({' '.join(str(exc).split())[:120]})") from None
    return check_nesting(data, where, error)


def read_json_record(path: Any, what: str, max_bytes: int, error: type[SvmpcError]) -> dict[str, Any]:
    """A JSON file holding one object (a manifest, a verification record...)."""
    path = check_path_argument(path, what, error)
    data = parse_json_text(read_text_file(path, what, max_bytes, error), str(path), error)
    if not isinstance(data, dict):
        raise error(f"{path}: {what} must be a JSON object, got {type(data).__name__}")
    return data
