"""One-off: re-key the paper's iiwa records from the old iiwa file format's hash to kuka.toml's.

The shipped learned value (checkpoints/kuka_deepreach: manifest.json, verification.json) and the
braking extension's record (checkpoints/kuka_braking_extension.json) were made for the paper's iiwa
scenario in its own file format and carry that format's safety hash.  svmpc/config/scenarios/kuka.toml
is the same scenario in the arm format (tests/test_shipped_scenarios.py pins it equal), and the value
layer now computes the JAX port from it bit for bit the same (tests/test_arm_value_layer.py): only the
hash function changed.  This script replaces the old hash by ``ArmScenario.safety_hash()`` of kuka.toml
in those three files, leaving every other field (levels, counts, weights' SHA-256) as it is.

    PYTHONPATH=. python benchmarks/rekey_kuka_records.py [--old HASH]

Run once; a second run finds nothing to replace and says so.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from svmpc.atomic_files import write_text_atomic
from svmpc.scenarios.arm_scenario import load_arm_scenario

ROOT = Path(__file__).resolve().parents[1]
RECORDS = (
    ROOT / "svmpc/safety/learned/checkpoints/kuka_deepreach/manifest.json",
    ROOT / "svmpc/safety/learned/checkpoints/kuka_deepreach/verification.json",
    ROOT / "svmpc/safety/learned/checkpoints/kuka_braking_extension.json",
)
OLD_HASH = "cf2f11047c0fca8878ba9e6a29a2f674d980a6d60a69cb162c38a5b2d102df6e"  # the old format's kuka_default


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old", default=OLD_HASH, help="the hash to replace")
    args = parser.parse_args()
    new = load_arm_scenario(ROOT / "svmpc/config/scenarios/kuka.toml").safety_hash()
    for path in RECORDS:
        text = path.read_text()
        data = json.loads(text)
        if data.get("safety_hash") == new:
            print(f"{path.relative_to(ROOT)}: already {new[:12]}")
            continue
        if data.get("safety_hash") != args.old:
            raise SystemExit(f"{path}: safety_hash is {data.get('safety_hash')!r}, neither the old nor the new one")
        write_text_atomic(path, text.replace(f'"safety_hash": "{args.old}"', f'"safety_hash": "{new}"', 1))
        print(f"{path.relative_to(ROOT)}: {args.old[:12]} -> {new[:12]}")


if __name__ == "__main__":
    main()
