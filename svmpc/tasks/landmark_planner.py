"""A rule-based planner that resolves commands naming scenario landmarks.

"go to the dock" -> goal dock; "go to the dock via north bay" -> waypoint
north_bay, then the dock; "visit west gate then dock" -> the landmarks in the
order they are named.  Landmark names match with '_' read as a space, whole
words only, case-insensitively.  A command naming no landmark is refused.
"""

from __future__ import annotations

import re
from typing import Mapping

from svmpc.tasks.task_spec import MAX_TEXT_CHARS, TaskError, TaskSpec, parse_task_spec


class LandmarkPlanner:
    """Turns "go to <landmark> [via <landmark>, ...]" into a task (no model, no network)."""

    def __init__(self, landmarks: Mapping[str, tuple[float, float]]):
        self.landmarks = dict(landmarks)
        # Longest names first so that "north_bay_2" is not read as "north_bay".
        names = sorted(self.landmarks, key=len, reverse=True)
        self._pattern = re.compile(
            r"\b(" + "|".join(re.escape(n).replace("_", "[ _]") for n in names) + r")\b", re.IGNORECASE
        ) if names else None

    def plan(self, command: str) -> TaskSpec:
        """The task of ``command``, or TaskError if it names no known landmark."""
        if not isinstance(command, str) or not command.strip():
            raise TaskError("command: expected a non-empty text")
        if len(command) > MAX_TEXT_CHARS:
            raise TaskError(f"command: too long ({len(command)} characters)")
        parts = re.split(r"\b(?:via|through)\b", command, maxsplit=1, flags=re.IGNORECASE)
        main, via = parts[0], (parts[1] if len(parts) > 1 else "")
        head, tail = self._names(main), self._names(via)
        if not head and not tail:
            known = ", ".join(sorted(self.landmarks)) or "none"
            raise TaskError(f"command names no known landmark: {command.strip()[:80]!r}; known: {known}")
        if via and tail:
            if len(head) != 1:
                raise TaskError(f"command: expected one destination before 'via', got {len(head)}")
            route = tail + head
        else:
            route = head + tail
        data = {"goal": route[-1], "waypoints": route[:-1], "label": command.strip()[:200]}
        return parse_task_spec(data, self.landmarks, where="command")  # the default weights

    def _names(self, text: str) -> list[str]:
        if self._pattern is None or not text:
            return []
        return [m.group(1).lower().replace(" ", "_") for m in self._pattern.finditer(text)]
