"""Fuzzed inputs, one test per format: only svmpc's own errors may escape, no file is left behind.

Scenario TOML, task JSON/TOML, value-artifact metadata and the learned value's checkpoint
manifest, each mutated by Hypothesis (issue 18).  Together they run in well under a minute.
"""

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from svmpc.errors import SvmpcError
from shipped_files import REPO_ROOT

REPO = REPO_ROOT
# Examples per fuzzed input: 150 in the default suite (its time budget); SVMPC_FUZZ_EXAMPLES=2000 for a long hunt.
FUZZ_EXAMPLES = int(os.environ.get("SVMPC_FUZZ_EXAMPLES", "150"))
FUZZ = settings(max_examples=FUZZ_EXAMPLES, deadline=None, database=None, suppress_health_check=list(HealthCheck))

NASTY = ["", "nan", "inf", "-inf", "1e309", "-0", "0", "-1", "9" * 5000, '"fast"', "[]", "{}", "[[]]",
         "true", "1e-300", "\"\\u0000\"", "[1, 2, 3]", "[" * 50 + "]" * 50, "2024-01-01", "0x10"]
json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3),
    max_leaves=8,
)


@st.composite
def mutated_text(draw, base: str) -> bytes:
    """``base`` with a few deletions, insertions of nasty tokens and random bytes, or token swaps."""
    data = base.encode()
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["delete", "insert", "bytes", "swap", "truncate"]))
        at = draw(st.integers(0, len(data)))
        if kind == "delete":
            data = data[:at] + data[at + draw(st.integers(1, 40)):]
        elif kind == "insert":
            data = data[:at] + draw(st.sampled_from(NASTY)).encode() + data[at:]
        elif kind == "bytes":
            data = data[:at] + draw(st.binary(min_size=1, max_size=8)) + data[at:]
        elif kind == "truncate":
            data = data[:at]
        else:
            tokens = data.split(b" ")
            index = draw(st.integers(0, len(tokens) - 1))
            tokens[index] = draw(st.sampled_from(NASTY)).encode()
            data = b" ".join(tokens)
    return data


def _replace_at_random_path(draw, document):
    """Replace one value somewhere inside ``document`` (a dict/list tree) by a random JSON value."""
    node, steps = document, draw(st.integers(0, 3))
    for _ in range(steps):
        children = list(node.items()) if isinstance(node, dict) else list(enumerate(node)) \
            if isinstance(node, list) else []
        containers = [(k, v) for k, v in children if isinstance(v, (dict, list)) and v]
        if not containers:
            break
        _, node = draw(st.sampled_from(containers))
    if isinstance(node, dict) and node:
        key = draw(st.sampled_from(sorted(node)))
        if draw(st.booleans()):
            node[key] = draw(json_values)
        else:
            del node[key]
    elif isinstance(node, list) and node:
        node[draw(st.integers(0, len(node) - 1))] = draw(json_values)
    return document


def _only_our_errors(call):
    try:
        call()
    except SvmpcError as exc:
        assert str(exc) and "\n" not in str(exc)


def _only(folder: Path, names: set[str]) -> None:
    assert {p.name for p in folder.iterdir()} == names  # nothing half-written beside the inputs


# ---------------------------------------------------------------- scenario TOML
SCENARIO_TEXT = (REPO / "examples" / "unicycle3d.toml").read_text()


@settings(FUZZ, max_examples=min(200, FUZZ_EXAMPLES))  # each example builds a system: ~50 ms
@given(mutated_text(SCENARIO_TEXT))
def test_fuzzed_scenario_files(payload):
    from svmpc.scenarios import load_scenario

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "s.toml"
        path.write_bytes(payload)
        _only_our_errors(lambda: load_scenario(path))
        _only(Path(folder), {"s.toml"})


# ---------------------------------------------------------------- task JSON / TOML
TASK = {"goal": "dock", "waypoints": [[1.0, 2.0], "north_bay"], "waypoint_radius": 0.3,
        "weights": {"distance": 1.0, "terminal": 10.0, "control": 0.1}, "label": "fuzz"}
TASK_TOML = ('goal = "dock"\nwaypoints = [[1.0, 2.0], "north_bay"]\nwaypoint_radius = 0.3\nlabel = "fuzz"\n'
             "[weights]\ndistance = 1.0\nterminal = 10.0\ncontrol = 0.1\n")
LANDMARKS = {"dock": (1.0, 1.0), "north_bay": (0.0, 3.0)}


@FUZZ
@given(st.data())
def test_fuzzed_task_files(data):
    from svmpc.tasks import load_task_spec, parse_task_json, parse_task_toml

    if data.draw(st.booleans()):
        text = json.dumps(_replace_at_random_path(data.draw, json.loads(json.dumps(TASK))))
        payload, suffix = data.draw(st.sampled_from([text.encode(), data.draw(mutated_text(text))])), ".json"
    else:
        payload, suffix = data.draw(mutated_text(TASK_TOML)), ".toml"
    text = payload.decode("utf-8", "replace")
    _only_our_errors(lambda: parse_task_json(text, LANDMARKS))
    _only_our_errors(lambda: parse_task_toml(text, LANDMARKS))
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / f"t{suffix}"
        path.write_bytes(payload)
        _only_our_errors(lambda: load_task_spec(path, LANDMARKS))
        _only(Path(folder), {path.name})


# ---------------------------------------------------------------- value-artifact metadata
def _small_artifact(folder: Path) -> Path:
    from svmpc.safety.scenario_value import scenario_grid_spec
    from svmpc.scenarios.shipped import load_shipped
    from svmpc.safety.grid_spec import GridSpec
    from svmpc.safety.grid_value_function import GridValueFunction
    from svmpc.safety.value_artifact import save_value_function
    from svmpc.systems.registry import describe_system

    scenario = load_shipped("dubins")
    full = scenario_grid_spec(scenario)
    spec = GridSpec(full.lower, full.upper, (5, 5, 4, 3), full.periodic, full.axis_names)
    values = (np.hypot(*np.moveaxis(spec.node_states()[..., :2], -1, 0)) - 1.0).astype(np.float32)
    metadata = {"system": describe_system(scenario.system), "safety_hash": "0" * 64,
                "scenario": {"name": "fuzz"}, "convergence": {"converged": True, "residual": 1e-4,
                                                              "safe_fraction": 0.5},
                "certificate": {"level": 0.05, "eps": 0.01, "beta": 1e-6, "samples": 10, "horizon_s": 2.0,
                                "time_step": 0.01, "substeps": 4, "seed": 0, "levels_tried": []}}
    return save_value_function(GridValueFunction(values, spec, scenario.system, metadata),
                               folder / "v.npz")


_ARTIFACT_ARRAYS: dict = {}


def _artifact_arrays() -> dict:
    if not _ARTIFACT_ARRAYS:
        with tempfile.TemporaryDirectory() as folder:
            with np.load(_small_artifact(Path(folder)), allow_pickle=False) as archive:
                _ARTIFACT_ARRAYS.update({key: archive[key] for key in archive.files})
    return dict(_ARTIFACT_ARRAYS)


@FUZZ
@given(st.data())
def test_fuzzed_artifact_metadata(data):
    from svmpc.safety.grid_certificate import certificate_of
    from svmpc.safety.value_artifact import check_value_for, read_value_function

    arrays = _artifact_arrays()
    metadata = json.loads(str(arrays["metadata"]))
    if data.draw(st.booleans()):
        text = json.dumps(_replace_at_random_path(data.draw, metadata))
    else:
        text = data.draw(mutated_text(json.dumps(metadata))).decode("utf-8", "replace")
    arrays["metadata"] = np.asarray(text)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "bad.npz"
        with open(path, "wb") as handle:
            np.savez(handle, **arrays)

        def use():
            vf = read_value_function(path)
            certificate = certificate_of(vf)
            if certificate is not None:
                max(0.1, certificate.level)
            vf.safe_control(np.array([0.0, 2.0, 0.0, 1.0]))
            check_value_for(vf, str(path), "0" * 64, vf.spec, "svmpc value")

        _only_our_errors(use)
        _only(Path(folder), {"bad.npz"})


# ---------------------------------------------------------------- checkpoint manifest
@FUZZ
@given(st.data())
def test_fuzzed_checkpoint_manifest(data):
    from svmpc.safety.learned.checkpoint import default_checkpoint_path, load_checkpoint
    from svmpc.scenarios.shipped import load_shipped

    source = default_checkpoint_path()
    manifest = json.loads((source / "manifest.json").read_text())
    if data.draw(st.booleans()):
        payload = json.dumps(_replace_at_random_path(data.draw, manifest)).encode()
    else:
        payload = data.draw(mutated_text(json.dumps(manifest)))
    with tempfile.TemporaryDirectory() as folder:
        copy = Path(folder) / "ckpt"
        shutil.copytree(source, copy)
        (copy / "manifest.json").write_bytes(payload)
        _only_our_errors(lambda: load_checkpoint(copy, _KUKA.setdefault("s", load_shipped("kuka-paper"))))
        _only(copy, {p.name for p in source.iterdir()})


_KUKA: dict = {}
