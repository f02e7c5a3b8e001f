"""Turn a user's state into a float array, or refuse it with the project's StateError.

None, strings, complex numbers, arbitrary objects and wrong shapes become one
StateError line, never a raw TypeError or ValueError from numpy.  Every value
function and system checks states through here.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from svmpc.errors import StateError


def as_real_array(state: Any, shape: tuple[int | None, ...], what: str = "state") -> np.ndarray:
    """``state`` as a float array of ``shape`` (None: any length), else StateError in one line.

    None, strings, complex numbers, objects and wrong shapes are refused (never a raw
    TypeError or ValueError from numpy).
    """
    if state is None or isinstance(state, (str, bytes)):
        raise StateError(f"expected a {what} of real numbers, got {type(state).__name__}")
    try:
        array = np.asarray(state)
    except (TypeError, ValueError) as exc:
        raise StateError(f"expected a {what} of real numbers ({exc})") from None
    if array.dtype.kind not in "iuf":
        raise StateError(f"expected a {what} of real numbers, got values of type {array.dtype}")
    if len(array.shape) != len(shape) or any(n is not None and m != n for m, n in zip(array.shape, shape)):
        wanted = "(" + ", ".join("N" if n is None else str(n) for n in shape) + ("," if len(shape) == 1 else "") + ")"
        raise StateError(f"expected a {what} of shape {wanted}, got shape {array.shape}")
    return array.astype(np.float64, copy=False)


def as_real_vector(state: Any, what: str = "state") -> np.ndarray:
    """``state`` as a float array of whatever shape it has (checked by the caller), else StateError."""
    try:
        ndim = np.ndim(state)
    except (TypeError, ValueError) as exc:
        raise StateError(f"expected a {what} of real numbers ({exc})") from None
    return as_real_array(state, (None,) * ndim, what)
