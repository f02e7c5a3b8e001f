"""One-off: rewrite the shipped verification records (old per-mode layouts) as VerificationRecord JSON.

Same numbers; run once at the commit that introduced VerificationRecord.
"""

import json
import sys
from dataclasses import asdict

from svmpc.safety.learned.verification import VerificationRecord, save_record

COMMON = ("eps", "beta", "samples", "violations", "eps_achieved", "passed", "rounds", "confidence",
          "calibration_samples", "calibration_violations", "horizon_steps", "volume", "seed", "seconds",
          "safety_hash", "command", "note")


def migrate(old: dict, level_key: str, settings: dict, calibration_level, params, extra_note: str = "") -> dict:
    volume = dict(old["volume"])
    volume.setdefault("verified_fraction", volume.get("extension_fraction", 0.0))
    fields = {k: old[k] for k in COMMON if k in old}
    fields.update(mode=old["mode"], policy=old.get("policy", "plan-then-brake"), level=old[level_key],
                  calibration_level=calibration_level, volume=volume, scenario_name="kuka-default",
                  params_sha256=params, settings=settings,
                  round_log=tuple({"level": r.get("level", r.get("delta")), "violations": r["violations"],
                                   "eps": r["eps"]} for r in old.get("round_log", ())),
                  note=(old.get("note", "") + extra_note).strip("; "))
    return asdict(VerificationRecord(**fields))


if __name__ == "__main__":
    union_path, extension_path, out_union = sys.argv[1:4]
    union = json.load(open(union_path))
    record = migrate(union, "delta", {k: union[k] for k in ("braking_check_samples", "braking_check_violations")},
                     0.1876, union["params_sha256"],
                     "; run at commit f9aa8cf as 'svmpc verify kuka --checkpoint COPY' on a copy of kuka_deepreach")
    record["command"] = "svmpc verify kuka"
    save_record(VerificationRecord(**{**record, "round_log": tuple(record["round_log"])}), out_union)
    ext = json.load(open(extension_path))
    record = migrate(ext, "level", {"plan": ext["plan"]}, ext["calibration_level"], None)
    record["command"] = "svmpc verify kuka --mode extended"
    save_record(VerificationRecord(**{**record, "round_log": tuple(record["round_log"])}), extension_path)
