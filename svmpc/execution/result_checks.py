"""What a study's ``JobBatch.check`` asks of a result read back from a job record (``--resume``).

Each check raises ValueError with a short reason (the record names the file,
the line and the job); the result codec has already checked the types of a
dataclass's fields.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def expect_type(result: Any, cls: type) -> None:
    """``result`` is a ``cls``."""
    if not isinstance(result, cls):
        raise ValueError(f"a {type(result).__name__}, not a {cls.__name__}")


def expect_equal(name: str, got: Any, want: Any) -> None:
    """The result's ``name`` is the job's."""
    if type(got) is not type(want) or got != want:
        raise ValueError(f"its {name} is {got!r:.40}, the job's is {want!r:.40}")


def expect_failure_step(failed: bool, failure_step: int | None, rows: int) -> None:
    """A failed rollout has a failure step within its states, a successful one none."""
    if failed != (failure_step is not None) or (failure_step is not None and not 0 <= failure_step < rows):
        raise ValueError(f"failed={failed} disagrees with failure_step={failure_step!r:.20}")


def expect_states(states: np.ndarray, initial_state: Any | None, dimension: int) -> int:
    """Rows of ``dimension`` finite-or-not floats, the first the job's initial state; the row count."""
    if states.ndim != 2 or states.shape[0] < 1 or states.shape[1] != dimension or states.dtype.kind != "f":
        raise ValueError(f"states of shape {states.shape} and dtype {states.dtype}, not rows of {dimension} floats")
    if initial_state is not None and not np.array_equal(states[0], np.asarray(initial_state, dtype=float)):
        raise ValueError("its first state is not the job's initial state")
    return int(states.shape[0])


def expect_vector(name: str, values: np.ndarray, length: int | None = None, kind: str = "fiu") -> None:
    """A 1-D array (of ``length`` entries, if given) of a numeric dtype kind in ``kind``."""
    if values.ndim != 1 or values.dtype.kind not in kind or (length is not None and values.shape[0] != length):
        want = "" if length is None else f" of {length}"
        raise ValueError(f"{name} of shape {values.shape} and dtype {values.dtype}, not a vector{want}")
