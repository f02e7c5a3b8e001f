"""The scenario's section of a language-model planner's prompt: its landmarks in plain words.

A small local model follows short, concrete instructions better than a
schema alone: what the robot is, what each landmark is, how "A, then B"
maps to ``waypoints`` and ``goal``, and two examples.  The shipped
scenarios have a hand-written note (:data:`SCENARIO_NOTES`, and
:data:`ARM_SCENARIO_NOTES` for the arm's places); any other scenario gets its
landmark list, those inside an obstacle said so.  A section stays under
:data:`MAX_SECTION_CHARS` characters (the JSON Schema comes on top).
"""

from __future__ import annotations

from typing import Collection, Mapping

MAX_SECTION_CHARS = 1500

SCENARIO_NOTES: dict[str, str] = {
    "dubins": (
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

def _how(kind: str, point: str, names: Collection[str] | None, first: str = "dock",
         second: str = "north_bay") -> str:
    """How to answer, with examples on the scenario's own names (None: on ``first`` and ``second``)."""
    if names is not None:
        ordered = sorted(names)
        first, second = (ordered + ["", ""])[:2]
    lines = [
        "How to answer:",
        f"- Use a {kind} name (a string) for every place the command names; use {point} only for a place "
        "given as numbers.",
        "- \"goal\" is the LAST place. Places before it go, in order, into \"waypoints\".",
        "- Leave out every other field unless the command asks for it.",
    ]
    if first:
        lines += ["Examples:", f"\"go to the {_words(first)}\" -> {{\"goal\": \"{first}\"}}"]
    if first and second:
        lines.append(f"\"go to the {_words(first)}, then the {_words(second)}\" -> "
                     f"{{\"goal\": \"{second}\", \"waypoints\": [\"{first}\"]}}")
    return "\n".join(lines) + "\n"


def _words(name: str) -> str:
    return name.replace("_", " ")


_BLOCKED = ": blocked (inside an obstacle or outside the walls): the robot can only get near it"
MAX_LISTED_PLACES = 8  # a generated section lists at most this many (the prompt lists all with coordinates)


def scenario_prompt_section(name: str, landmarks: Mapping[str, tuple[float, float]],
                            blocked: Collection[str] = (), robot: str = "The robot") -> str:
    """The prompt's scenario part: the map note (or the landmark list) and how to answer.

    A scenario without a hand-written note gets its landmark list; ``blocked`` names the landmarks inside
    the failure set (said so, in words a small model follows); ``robot`` names the robot (e.g. its system)."""
    note = SCENARIO_NOTES.get(name)
    if note is None:
        note = f"{robot} drives in the plane. Named places:\n{_listed(landmarks, blocked)}"
        return (note + _how("landmark", "[x, y]", landmarks))[:MAX_SECTION_CHARS]
    return (note + _how("landmark", "[x, y]", None))[:MAX_SECTION_CHARS]


def _listed(places: Mapping[str, object], blocked: Collection[str] = ()) -> str:
    names = sorted(places)
    lines = [f"- {place}" + (_BLOCKED if place in blocked else "") for place in names[:MAX_LISTED_PLACES]]
    if len(names) > MAX_LISTED_PLACES:
        lines.append(f"- ... and {len(names) - MAX_LISTED_PLACES} more (listed above)")
    return "\n".join(lines or ["- none"]) + "\n"


ARM_SCENARIO_NOTES: dict[str, str] = {
    "kuka-default": (
        "- shelf: left of the post (y > 0), at table height.\n"
        "- tray: right of the post (y < 0), at table height.\n"
        "- bin: behind the post, low.\n"
        "- home: above the arm's base.\n"
    ),
}
ARM_SCENARIO_NOTES["kuka"] = ARM_SCENARIO_NOTES["kuka-default"]  # the same iiwa and places as an arm file
ARM_SCENARIO_NOTES["kuka-paper"] = ARM_SCENARIO_NOTES["kuka-default"]  # the paper's setting of the same arm


def arm_prompt_section(name: str, places: Mapping[str, tuple[float, float, float]], obstacle: str = "") -> str:
    """The arm prompt's scenario part: the obstacle in words, the places (a note, or their list), how to answer."""
    note = ARM_SCENARIO_NOTES.get(name)
    if note is not None and sorted(places) != sorted(line[2:].split(":")[0] for line in note.splitlines()):
        note = None  # a file of that name with other places: list its own
    head = "The arm stands at the origin." + (f" {obstacle}" if obstacle else "") + " Named places:\n"
    if note is None:
        return (head + _listed(places) + _how("place", "[x, y, z]", places))[:MAX_SECTION_CHARS]
    return (head + note + _how("place", "[x, y, z]", None, "tray", "shelf"))[:MAX_SECTION_CHARS]
