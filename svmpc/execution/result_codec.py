"""Job results to JSON and back, exactly: dataclasses of svmpc, numpy arrays, tuples, non-finite floats.

Arrays are stored as their raw bytes (base64) with dtype and shape, and finite
floats as JSON numbers (Python writes the shortest repr that reads back to the
same double), so a decoded result equals the original bit for bit.  Only
dataclasses and enums defined in svmpc modules are decoded, and a dataclass's
fields must hold what their annotations say (``bool``, ``int``, ``float``,
``str``, arrays, ``X | None``, tuples...): a record edited to say
``failed: "yes"`` is refused rather than decoded.  Anything else in a record is
refused.
"""

from __future__ import annotations

import base64
import dataclasses
import enum
import functools
import importlib
import math
import types
import typing
from typing import Any

import numpy as np

from svmpc.errors import ArtifactError

_TRUSTED_PREFIX = "svmpc."


def encode_result(value: Any) -> Any:
    """``value`` as JSON-compatible data (see :func:`decode_result`)."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, enum.Enum):
        return {"__enum__": _name_of(type(value)), "value": encode_result(value.value)}
    if isinstance(value, np.generic):  # before float: np.float64 is a float
        if isinstance(value, np.void) or value.dtype.hasobject:
            raise TypeError(f"cannot record a numpy {value.dtype}")
        return {"__numpy__": value.dtype.str, "value": encode_result(value.item())}
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else {"__float__": repr(value)}
    if isinstance(value, np.ndarray):
        if value.dtype.hasobject:
            raise TypeError("object arrays cannot be recorded")
        return {"__ndarray__": value.dtype.str, "shape": list(value.shape),
                "data": base64.b64encode(np.ascontiguousarray(value).tobytes()).decode("ascii")}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = {f.name: encode_result(getattr(value, f.name)) for f in dataclasses.fields(value) if f.init}
        return {"__dataclass__": _name_of(type(value)), "fields": fields}
    if isinstance(value, tuple):
        return {"__tuple__": [encode_result(v) for v in value]}
    if isinstance(value, list):
        return [encode_result(v) for v in value]
    if isinstance(value, dict):
        if not all(isinstance(k, str) for k in value):
            raise TypeError("only dictionaries with string keys can be recorded")
        if any(k.startswith("__") for k in value):
            raise TypeError("dictionary keys starting with '__' are reserved by the record")
        return {k: encode_result(v) for k, v in value.items()}
    raise TypeError(f"cannot record a {type(value).__name__}")


def decode_result(data: Any, where: str = "job record") -> Any:
    """The value :func:`encode_result` encoded; ArtifactError on anything it would not write."""
    if data is None or isinstance(data, (bool, str, int, float)):
        return data
    if isinstance(data, list):
        return [decode_result(v, where) for v in data]
    if not isinstance(data, dict):
        raise ArtifactError(f"{where}: unexpected {type(data).__name__} in a job result")
    try:
        if "__float__" in data:
            return float(data["__float__"])
        if "__tuple__" in data:
            return tuple(decode_result(v, where) for v in data["__tuple__"])
        if "__ndarray__" in data:
            dtype = np.dtype(data["__ndarray__"])
            if dtype.hasobject:
                raise ValueError("object dtype")
            raw = base64.b64decode(data["data"], validate=True)
            return np.frombuffer(raw, dtype=dtype).reshape([int(n) for n in data["shape"]]).copy()
        if "__numpy__" in data:
            return np.dtype(data["__numpy__"]).type(decode_result(data["value"], where))
        if "__enum__" in data:
            return _trusted_class(data["__enum__"], where, enum.Enum)(decode_result(data["value"], where))
        if "__dataclass__" in data:
            cls = _trusted_class(data["__dataclass__"], where)
            if not dataclasses.is_dataclass(cls):
                raise ValueError(f"{data['__dataclass__']} is not a dataclass")
            fields = {k: decode_result(v, where) for k, v in data["fields"].items()}
            _check_field_types(cls, fields, where)
            return cls(**fields)
    except ArtifactError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ArtifactError(f"{where}: malformed job result ({exc.__class__.__name__}: {exc})") from None
    if any(k.startswith("__") for k in data):
        raise ArtifactError(f"{where}: unknown tag in a job result: {sorted(data)[0]!r:.40}")
    return {k: decode_result(v, where) for k, v in data.items()}


def _name_of(cls: type) -> str:
    return f"{cls.__module__}:{cls.__qualname__}"


def _trusted_class(name: Any, where: str, base: type | None = None) -> type:
    if not isinstance(name, str) or ":" not in name or not name.startswith(_TRUSTED_PREFIX):
        raise ArtifactError(f"{where}: a job result names {name!r:.60}, not an svmpc class")
    module_name, qualname = name.split(":", 1)
    try:
        target: Any = importlib.import_module(module_name)
        for part in qualname.split("."):
            target = getattr(target, part)
    except (ImportError, AttributeError):
        raise ArtifactError(f"{where}: a job result names {name!r:.60}, which this svmpc does not define") from None
    if not isinstance(target, type) or (base is not None and not issubclass(target, base)):
        raise ArtifactError(f"{where}: {name!r:.60} is not a class a job result may hold")
    return target


@functools.lru_cache(maxsize=None)
def _field_hints(cls: type) -> dict[str, Any]:
    """The resolved annotations of ``cls``'s fields ({} when they cannot be resolved: then none is checked)."""
    try:
        return typing.get_type_hints(cls)
    except Exception:  # a forward reference only a type checker sees
        return {}


def _check_field_types(cls: type, fields: dict[str, Any], where: str) -> None:
    hints = _field_hints(cls)
    for name, value in fields.items():
        if name in hints and not _conforms(value, hints[name]):
            raise ArtifactError(f"{where}: field {name!r:.40} of a {cls.__name__} holds a {type(value).__name__}, "
                                f"not {_hint_name(hints[name])}")


def _conforms(value: Any, hint: Any) -> bool:
    """Whether ``value`` is what ``hint`` says (hints this does not know are accepted)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is Any:
        return True
    if hint is type(None):
        return value is None
    if origin in (typing.Union, types.UnionType):
        return any(_conforms(value, arg) for arg in args)
    if hint is bool:
        return isinstance(value, (bool, np.bool_))
    if hint is int:
        return isinstance(value, (int, np.integer)) and not isinstance(value, bool)
    if hint is float:
        return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    if origin is tuple:
        if not isinstance(value, tuple):
            return False
        if len(args) == 2 and args[1] is Ellipsis:
            return all(_conforms(v, args[0]) for v in value)
        return not args or (len(args) == len(value) and all(_conforms(v, a) for v, a in zip(value, args)))
    if origin is list:
        return isinstance(value, list) and (not args or all(_conforms(v, args[0]) for v in value))
    if origin is dict:
        return isinstance(value, dict)
    if isinstance(hint, type):
        return isinstance(value, hint)
    return True  # Literal, Callable, type variables...: not checked here


def _hint_name(hint: Any) -> str:
    return getattr(hint, "__name__", None) or str(hint).replace("typing.", "")[:60]
