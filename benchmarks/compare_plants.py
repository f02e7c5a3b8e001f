"""Do svmpc's plant and MuJoCo's agree on every verdict of an arm study? Trial by trial, from two results.json.

    svmpc study --scenario examples/arms/panda_table.toml --trials 20 --workers 2 --out A
    svmpc study --scenario examples/arms/panda_table.toml --trials 20 --workers 2 --plant mujoco --out B
    python benchmarks/compare_plants.py A/results.json B/results.json

The two runs must start from the same initial states (the same scenario, seed and trial count).  Per
method and trial it compares the study's verdicts: success (no sphere collision, no limit left), the
sphere collision, a joint limit left, the mesh referee's collision (coal, the URDF's triangle meshes) and
arrival at the goal, and where the study has them the self-collision verdicts (spheres, meshes) and the
movers' (collisions while moving and contacts at rest, spheres and meshes); and MuJoCo's own contact verdict (its contacts, meshes as convex hulls) against the mesh referee's in
either run.  It prints a Markdown table (one row per trial, the disagreeing ones marked) and a summary
with the largest differences of the measured figures; exit status 0 when every verdict agrees.
"""

from __future__ import annotations

import json
import sys

VERDICTS = ("success", "collided", "joint_limits_violated", "mesh_collided", "arrived")
# compared where both runs have them ([collision] self = true; [[movers]])
OPTIONAL_VERDICTS = ("self_collided", "mesh_self_collided", "mover_collided", "mover_rest_contact",
                     "mesh_mover_collided", "mesh_mover_rest_contact")


def _mark(value: object) -> str:
    return {True: "yes", False: "no", None: "-"}.get(value, str(value))  # type: ignore[arg-type]


def _arrival(trial: dict) -> str:
    return "-" if trial.get("arrival_time") is None else f"{trial['arrival_time']:.2f}"


def compare(ours: dict, theirs: dict) -> tuple[list[str], int]:
    """The report's lines and the number of trials whose verdicts disagree."""
    if ours["initial_states"] != theirs["initial_states"]:
        raise SystemExit("the two runs did not start from the same initial states")
    plants = (ours.get("plant", {}).get("name", "svmpc"), theirs.get("plant", {}).get("name", "svmpc"))
    lines = [f"plants: {plants[0]} (A) vs {plants[1]} (B); B: {theirs.get('plant', {}).get('description', '')}", "",
             "| method | trial | success A / B | sphere collision A / B | limit left A / B | mesh collision A / B "
             "| MuJoCo contact B | arrived (s) A / B | final distance A / B (m) | agree |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    first = next((trials[0] for trials in ours["trials"].values() if trials), {})
    verdicts = VERDICTS + tuple(k for k in OPTIONAL_VERDICTS if first.get(k) is not None)
    disagreements, total = 0, 0
    largest = {"final_distance": 0.0, "min_distance": 0.0, "mesh_min_distance": 0.0, "arrival_time": 0.0}
    contact_vs_mesh = [0, 0, 0]  # agree with the mesh referee of run B, of run A, trials
    mover_vs_mesh = [0, 0]  # MuJoCo's mover contacts while moving agree with B's mesh verdict on the movers, trials
    for method in ours["trials"]:
        for a, b in zip(ours["trials"][method], theirs["trials"][method]):
            total += 1
            same = all(a.get(k) == b.get(k) for k in verdicts)
            disagreements += not same
            contact = b.get("contact_collided")
            mover_contact = b.get("contact_mover_collided")
            if mover_contact is not None and a.get("mesh_mover_collided") is not None:
                mover_vs_mesh[0] += mover_contact == b["mesh_mover_collided"]
                mover_vs_mesh[1] += 1
            if contact is not None:
                contact_vs_mesh[0] += contact == b["mesh_collided"]
                contact_vs_mesh[1] += contact == a["mesh_collided"]
                contact_vs_mesh[2] += 1
            for key in largest:
                if a.get(key) is not None and b.get(key) is not None:
                    largest[key] = max(largest[key], abs(float(a[key]) - float(b[key])))
            lines.append(
                f"| {method} | {a['trial']} | {_mark(a['success'])} / {_mark(b['success'])} | "
                f"{_mark(a['collided'])} / {_mark(b['collided'])} | {_mark(a['joint_limits_violated'])} / "
                f"{_mark(b['joint_limits_violated'])} | {_mark(a['mesh_collided'])} / "
                f"{_mark(b['mesh_collided'])} | {_mark(contact)} | {_arrival(a)} / {_arrival(b)} | "
                f"{a['final_distance']:.4f} / {b['final_distance']:.4f} | {'yes' if same else '**NO**'} |")
    lines += ["", f"verdicts ({', '.join(verdicts)}) agree in {total - disagreements} of {total} trials"]
    if contact_vs_mesh[2]:
        lines.append(f"MuJoCo's contact verdict agrees with the mesh referee in {contact_vs_mesh[0]} of "
                     f"{contact_vs_mesh[2]} trials on B's states and {contact_vs_mesh[1]} on A's")
    if mover_vs_mesh[1]:
        lines.append(f"MuJoCo's mover contacts while moving agree with the mesh referee's movers verdict in "
                     f"{mover_vs_mesh[0]} of {mover_vs_mesh[1]} trials on B's states")
    lines.append("largest |A - B|: " + ", ".join(f"{k} {v:.2e}" for k, v in largest.items()))
    return lines, disagreements


def main() -> int:
    if len(sys.argv) != 3:
        print(__doc__.strip().splitlines()[0], file=sys.stderr)
        print("usage: python benchmarks/compare_plants.py A/results.json B/results.json", file=sys.stderr)
        return 2
    ours, theirs = (json.load(open(path)) for path in sys.argv[1:3])
    lines, disagreements = compare(ours, theirs)
    print("\n".join(lines))
    return 0 if disagreements == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
