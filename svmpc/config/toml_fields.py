"""Strict readers for fields of a parsed TOML table.

Each reader takes the table, the key and a dotted location used in error
messages, and either returns a clean Python value or raises
:class:`~svmpc.errors.ConfigError` with a one-line message naming the field.
"""

from __future__ import annotations

import hashlib
import json
import math
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from svmpc.config.limits import MAX_FILE_NUMBER
from svmpc.errors import ConfigError


def read_toml(path: Path) -> dict[str, Any]:
    """Parse a scenario TOML file: size, encoding, syntax and nesting problems become ConfigError."""
    from svmpc.config.input_files import parse_toml_text, read_text_file
    from svmpc.config.limits import MAX_SCENARIO_FILE_BYTES

    text = read_text_file(path, "scenario file", MAX_SCENARIO_FILE_BYTES, ConfigError)
    return parse_toml_text(text, str(path), ConfigError)


def shipped_scenario_path(filename: str) -> Path:
    """Path of a scenario file shipped in ``svmpc/config/scenarios``."""
    return Path(str(resources.files("svmpc.config") / "scenarios" / filename))


def canonical_sha256(data: Mapping[str, Any]) -> str:
    """SHA-256 of the canonical JSON (sorted keys, no spaces) of ``data``."""
    canonical = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()


def unknown_fields_message(where: str, unknown: Any, allowed: Any) -> str:
    """One line naming the unknown keys (at most 5; a key with a newline or other unprintable character is
    quoted, so the message stays one line)."""
    names = sorted((key if key.isprintable() else repr(key))[:40] for key in map(str, unknown))
    shown = ", ".join(names[:5]) + (f" and {len(names) - 5} more" if len(names) > 5 else "")
    return f"{where}: unknown field(s) {shown}; allowed: {', '.join(sorted(allowed))}"


def reject_unknown_keys(table: Mapping[str, Any], allowed: set[str], where: str) -> None:
    """Refuse keys that the format does not define (typos must not pass silently)."""
    unknown = set(table) - allowed
    if unknown:
        raise ConfigError(unknown_fields_message(where, unknown, allowed))


def sub_table(table: Mapping[str, Any], key: str, where: str) -> Mapping[str, Any]:
    """Return a required sub-table."""
    if key not in table:
        raise ConfigError(f"{where}: missing table [{key}]")
    value = table[key]
    if not isinstance(value, Mapping):
        raise ConfigError(f"{where}.{key}: expected a table")
    return value


def check_file_number(value: float, label: str) -> None:
    """Refuse a finite number of a scenario file beyond ``MAX_FILE_NUMBER`` in magnitude (``label``: its field)."""
    if abs(value) > MAX_FILE_NUMBER:
        raise ConfigError(f"{label}: {value:g} is larger in magnitude than {MAX_FILE_NUMBER:g}")


def read_float(
    table: Mapping[str, Any],
    key: str,
    where: str,
    *,
    minimum: float | None = None,
    strictly_positive: bool = False,
    default: float | None = None,
) -> float:
    """Read a finite real number, optionally bounded below."""
    if key not in table:
        if default is not None:
            return default
        raise ConfigError(f"{where}: missing field '{key}'")
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{where}.{key}: expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(f"{where}.{key}: must be finite, got {value}")
    check_file_number(value, f"{where}.{key}")
    if strictly_positive and value <= 0.0:
        raise ConfigError(f"{where}.{key}: must be > 0, got {value}")
    if minimum is not None and value < minimum:
        raise ConfigError(f"{where}.{key}: must be >= {minimum}, got {value}")
    return value


def read_int(
    table: Mapping[str, Any], key: str, where: str, *, minimum: int, default: int | None = None
) -> int:
    """Read an integer no smaller than ``minimum``."""
    if key not in table:
        if default is not None:
            return default
        raise ConfigError(f"{where}: missing field '{key}'")
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{where}.{key}: expected an integer, got {value!r}")
    if value < minimum:
        raise ConfigError(f"{where}.{key}: must be >= {minimum}, got {value}")
    return value


_REQUIRED: Any = object()


def read_vector(table: Mapping[str, Any], key: str, where: str, length: int | None, *, positive: bool = False,
                default: Any = _REQUIRED, per: str = "") -> Any:
    """Read a list of finite numbers: ``length`` of them (any number when None), each > 0 with ``positive``.

    Absent: ``default`` when one is given, else a ConfigError. ``per`` names what each number is
    for in the length message (e.g. "one per controlled joint").
    """
    if key not in table:
        if default is _REQUIRED:
            raise ConfigError(f"{where}: missing field '{key}'")
        return default
    value = table[key]
    count = f"{length} " if length is not None else ""
    if not isinstance(value, (list, tuple)) or (not per and length is not None and len(value) != length):
        raise ConfigError(f"{where}.{key}: expected a list of {count}numbers, got {value!r}")
    out = []
    for index, item in enumerate(value):
        if isinstance(item, bool) or not isinstance(item, (int, float)) or not math.isfinite(item):
            raise ConfigError(f"{where}.{key}[{index}]: expected a finite number, got {item!r}")
        check_file_number(item, f"{where}.{key}[{index}]")
        if positive and float(item) <= 0.0:
            raise ConfigError(f"{where}.{key}[{index}]: must be > 0, got {item}")
        out.append(float(item))
    if length is not None and len(out) != length:
        raise ConfigError(f"{where}.{key}: expected {length} numbers ({per}), got {len(out)}")
    return tuple(out)


def read_name(table: Mapping[str, Any], where: str, default: str) -> str:
    """Read the optional non-empty string ``name`` without control characters (``default`` when absent)."""
    name = table.get("name", default)
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{where}.name: expected a non-empty string")
    if any(ord(c) < 32 or ord(c) == 127 for c in name):  # a NUL reached matplotlib's titles as missing glyphs
        raise ConfigError(f"{where}.name: control characters are not allowed, got {name!r}")
    return name


def read_choice(
    table: Mapping[str, Any], key: str, where: str, choices: tuple[str, ...], default: str
) -> str:
    """Read a string from a fixed set of choices."""
    value = table.get(key, default)
    if value not in choices:
        raise ConfigError(f"{where}.{key}: expected one of {', '.join(choices)}, got {value!r}")
    return value
