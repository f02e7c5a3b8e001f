"""The scenario's section of a language-model planner's prompt: its landmarks in plain words.

A small local model follows short, concrete instructions better than a
schema alone: what the robot is, what each landmark is, how "A, then B"
maps to ``waypoints`` and ``goal``, and two examples.  The shipped
scenarios have a hand-written note (:data:`SCENARIO_NOTES`); any other
scenario gets its landmark list.  A section stays under
:data:`MAX_SECTION_CHARS` characters (the JSON Schema comes on top).
"""

from __future__ import annotations

from typing import Mapping

MAX_SECTION_CHARS = 1500

SCENARIO_NOTES: dict[str, str] = {
    "dubins-default": (
        "The map is a 10 m x 10 m yard with round obstacles; the centre one holds the pillar.\n"
        "- dock: the charging dock on the east side.\n"
        "- north_bay / south_bay: parking bays at the top / bottom.\n"
        "- west_gate: the gate on the west side.\n"
        "- pillar: inside the centre obstacle (the robot can only get near it).\n"
    ),
    "dubins-dead-end": (
        "The map is a 10 m x 10 m yard with a U-shaped wall in the middle, open to the west.\n"
        "- dock: east of the U, behind its closed side.\n"
        "- north_bay / south_bay: parking bays at the top / bottom.\n"
        "- west_gate: the gate on the west side.\n"
        "- pocket: inside the U (entered from the west).\n"
        "- east_wall: inside the U's closed side (the robot can only get near it).\n"
    ),
}

_HOW = (
    "How to answer:\n"
    "- Use a landmark name (a string) for every place the command names; use [x, y] only for a place "
    "given as numbers.\n"
    "- \"goal\" is the LAST place. Places before it go, in order, into \"waypoints\".\n"
    "- Leave out every other field unless the command asks for it.\n"
    "Examples:\n"
    "\"go to the dock\" -> {\"goal\": \"dock\"}\n"
    "\"go to the dock, then the north bay\" -> {\"goal\": \"north_bay\", \"waypoints\": [\"dock\"]}\n"
)


def scenario_prompt_section(name: str, landmarks: Mapping[str, tuple[float, float]]) -> str:
    """The prompt's scenario part: the map note (or the landmark list) and how to answer."""
    note = SCENARIO_NOTES.get(name)
    if note is None:
        places = "\n".join(f"- {place}" for place in sorted(landmarks)) or "- none"
        note = f"The robot drives in the plane. Named places:\n{places}\n"
    return (note + _HOW)[:MAX_SECTION_CHARS]
