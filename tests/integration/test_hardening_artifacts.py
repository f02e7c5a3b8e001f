"""Value artifacts, learned-value checkpoints and the Python API under hostile inputs (issue 18).

Case 4 (artifact metadata of the wrong type, arrays that disagree, ``max_speed = "fast"``), case 10
(``value()`` with wrong shapes or types, ``read_value_function(None)``), case 11 (a text file
given as a value function) and the checkpoint manifest of the learned values.  The artifacts are
small hand-made grids: no solve.
"""

import json
import shutil

import numpy as np
import pytest

from svmpc.errors import ArtifactError, StateError
from svmpc.safety.scenario_value import scenario_grid_spec
from svmpc.safety.grid_spec import GridSpec
from svmpc.safety.grid_value_function import GridValueFunction
from svmpc.safety.value_artifact import array_checksum, read_value_function, save_value_function
from svmpc.scenarios.shipped import load_shipped
from svmpc.systems.registry import describe_system


@pytest.fixture(scope="module")
def small_value():
    scenario = load_shipped("dubins")
    full = scenario_grid_spec(scenario)
    spec = GridSpec(full.lower, full.upper, (6, 6, 5, 4), full.periodic, full.axis_names)
    x = spec.node_states()
    values = (np.hypot(x[..., 0], x[..., 1]) - 1.0).astype(np.float32)
    metadata = {"system": describe_system(scenario.system), "safety_hash": "0" * 64,
                "scenario": {"name": "small"}, "convergence": {"converged": True, "residual": 1e-4}}
    return GridValueFunction(values, spec, scenario.system, metadata)


@pytest.fixture()
def saved(small_value, tmp_path):
    return save_value_function(small_value, tmp_path / "v.npz")


def _arrays(path):
    with np.load(path, allow_pickle=False) as data:
        return {key: data[key] for key in data.files}


def _write(arrays, path, recompute_checksums=False):
    if recompute_checksums:
        metadata = json.loads(str(arrays["metadata"]))
        metadata["checksums"] = {k: array_checksum(arrays[k]) for k in metadata["checksums"]}
        arrays["metadata"] = np.asarray(json.dumps(metadata))
    with open(path, "wb") as handle:
        np.savez(handle, **arrays)
    return path


class Replace:
    """An edit's result that replaces the whole document (others edit it in place)."""

    def __init__(self, value):
        self.value = value


def _with_metadata(saved, tmp_path, edit):
    arrays = _arrays(saved)
    metadata = json.loads(str(arrays["metadata"]))
    edited = edit(metadata)
    arrays["metadata"] = np.asarray(json.dumps(edited.value if isinstance(edited, Replace) else metadata))
    return _write(arrays, tmp_path / "bad.npz")


def _refused(path, fragment=""):
    with pytest.raises(ArtifactError) as info:
        vf = read_value_function(path)
        vf.safe_control(np.array([0.0, 2.0, 0.0, 1.0]))
    assert fragment in str(info.value) and "\n" not in str(info.value)


def test_the_hand_made_artifact_loads_and_answers(saved):
    vf = read_value_function(saved)
    assert vf.safe_control(np.array([0.0, 2.0, 0.0, 1.0])).shape == (2,)


# ---------------------------------------------------------------- case 4
@pytest.mark.parametrize("edit, fragment", [
    (lambda m: Replace([]), "JSON object"),
    (lambda m: Replace("metadata"), "JSON object"),
    (lambda m: Replace(None), "JSON object"),
    (lambda m: m.update(system="dubins"), "system"),
    (lambda m: m.update(convergence=[]), "convergence"),
    (lambda m: m.update(scenario="small"), "scenario"),
    (lambda m: m.update(scenario={"name": 3}), "scenario"),
    (lambda m: m.update(checksums="none"), "checksums"),
    (lambda m: m["system"]["params"].update(max_speed="fast"), "max_speed"),
    (lambda m: m["system"]["params"].update(max_speed=None), "max_speed"),
    (lambda m: m["system"]["params"].update(max_speed=-1.0), "max_speed: must be > 0"),
    (lambda m: m["system"].update(params=[]), "params"),
    (lambda m: m["system"].update(kind=["builtin"]), "kind"),
    (lambda m: m["convergence"].update(converged="yes"), "converged"),
    (lambda m: m["convergence"].update(residual="small"), "residual"),
    (lambda m: m.update(certificate=[0.1]), "certificate"),
    (lambda m: m.update(certificate={"level": "high"}), "level"),
])
def test_metadata_of_the_wrong_type_is_refused(saved, tmp_path, edit, fragment):
    _refused(_with_metadata(saved, tmp_path, edit), fragment)


@pytest.mark.parametrize("change, fragment", [
    (lambda a: a.update(axis_names=a["axis_names"][:3]), "one length"),
    (lambda a: a.update(upper=a["lower"].copy()), "lower < upper"),
    (lambda a: a.update(shape=np.array([6, 6, 5, 5])), "shape"),
    (lambda a: a.update(axis_names=np.arange(4)), "types"),
    (lambda a: a.update(values=np.zeros((6, 6, 5, 4), np.float32) * np.nan), "NaN"),
])
def test_consistent_forgeries_of_disagreeing_arrays_are_refused(saved, tmp_path, change, fragment):
    arrays = _arrays(saved)
    change(arrays)
    _refused(_write(arrays, tmp_path / "forged.npz", recompute_checksums=True), fragment)


def test_cli_cache_with_a_broken_artifact_is_recomputed_not_a_traceback(saved, tmp_path):
    from svmpc.safety.value_artifact import load_or_compute

    bad = _with_metadata(saved, tmp_path, lambda m: m.update(scenario="oops"))
    lines = []
    sentinel = object()

    def compute():
        lines.append("computed")
        raise ArtifactError("stop here")  # not a real solve

    with pytest.raises(ArtifactError, match="stop here"):
        load_or_compute(None, bad, read_value_function, compute, (6, 6, 5, 4), log=lines.append)
    assert any("cache unusable" in line for line in lines) and "computed" in lines
    assert sentinel is not None


def test_archive_bigger_than_the_artifact_limit_is_refused(saved, monkeypatch):
    from svmpc.safety import value_artifact

    monkeypatch.setattr(value_artifact, "MAX_ARTIFACT_BYTES", 1000)
    with pytest.raises(ArtifactError, match="more than the 1,000"):
        read_value_function(saved)


# ---------------------------------------------------------------- case 10
@pytest.mark.parametrize("state", [np.zeros((4, 1)), 1.0, None, "abcd", [1j, 0, 0, 0], np.zeros(4, complex),
                                   [None] * 4, [[0.0] * 4], np.zeros(3), {"x": 1}, object()])
def test_value_api_with_a_bad_state_raises_state_error(small_value, state):
    for query in (small_value.value, small_value.value_and_gradient, small_value.safe_control):
        with pytest.raises(StateError):
            query(state)


@pytest.mark.parametrize("states", [np.zeros(4), None, "x", np.zeros((2, 3)), np.zeros((2, 4), complex)])
def test_batched_api_with_bad_states_raises_state_error(small_value, states):
    for query in (small_value.values_at, small_value.values_and_gradients, small_value.safe_controls):
        with pytest.raises(StateError):
            query(states)


def test_value_api_accepts_lists_tuples_and_integers(small_value):
    reference = small_value.value(np.array([0.0, 2.0, 0.0, 1.0]))
    assert small_value.value([0, 2, 0, 1]) == reference == small_value.value((0.0, 2.0, 0.0, 1.0))


@pytest.mark.parametrize("argument", [None, 123, 1.5, ["v.npz"], ""])
def test_load_value_function_of_a_non_path_raises_artifact_error(argument):
    with pytest.raises(ArtifactError, match="expected a file path"):
        read_value_function(argument)


# ---------------------------------------------------------------- case 11
@pytest.mark.parametrize("name", ["notes.txt", "value.npz", "value.npy"])
def test_text_file_as_a_value_is_a_sensible_one_line_error(tmp_path, name):
    path = tmp_path / name
    path.write_text("these are my notes\n")
    with pytest.raises(ArtifactError) as info:
        read_value_function(path)
    assert "not a value-function file" in str(info.value) and "pickle" not in str(info.value)


# ---------------------------------------------------------------- checkpoint manifest of the learned values
@pytest.fixture()
def checkpoint_copy(tmp_path):
    from svmpc.safety.learned.checkpoint import default_checkpoint_path

    folder = tmp_path / "ckpt"
    shutil.copytree(default_checkpoint_path(), folder)
    return folder


@pytest.fixture(scope="module")
def kuka():
    from svmpc.scenarios.shipped import load_shipped

    return load_shipped("kuka-paper")  # the paper's iiwa, for which the shipped checkpoint was trained


def _edit_manifest(folder, edit):
    path = folder / "manifest.json"
    manifest = json.loads(path.read_text())
    edited = edit(manifest)
    path.write_text(json.dumps(edited.value if isinstance(edited, Replace) else manifest))


def test_the_shipped_checkpoint_loads(checkpoint_copy, kuka):
    from svmpc.safety.learned.checkpoint import load_checkpoint

    assert load_checkpoint(checkpoint_copy, kuka).verification is not None


@pytest.mark.parametrize("edit", [
    lambda m: Replace([]), lambda m: Replace(None), lambda m: m.update(network="big"), lambda m: m.update(network=None),
    lambda m: m["network"].update(depth=10**9), lambda m: m["network"].update(width="wide"),
    lambda m: m["network"].update(depth=2), lambda m: m["network"].update(omega0=float("nan")),
    lambda m: m.update(horizon_s="1s"), lambda m: m.update(output_scale=[]), lambda m: m.update(safety_hash=1),
    lambda m: m.update(params_sha256=None), lambda m: m.pop("network"), lambda m: m.update(format_version="1"),
])
def test_malformed_manifest_is_an_artifact_error(checkpoint_copy, kuka, edit):
    from svmpc.safety.learned.checkpoint import load_checkpoint

    _edit_manifest(checkpoint_copy, edit)
    with pytest.raises(ArtifactError) as info:
        load_checkpoint(checkpoint_copy, kuka)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("payload", [b"\xff\xfe{\x00}\x00", b"\x00\x01\x02", b"{" * 100_000, b'{"a": ' + b"9" * 5000 + b"}"])
def test_unreadable_manifest_or_verification_record_is_an_artifact_error(checkpoint_copy, kuka, payload):
    from svmpc.safety.learned.checkpoint import load_checkpoint

    for name in ("manifest.json", "verification.json"):
        folder = checkpoint_copy.parent / f"c-{name}"
        shutil.copytree(checkpoint_copy, folder)
        (folder / name).write_bytes(payload)
        with pytest.raises(ArtifactError):
            load_checkpoint(folder, kuka)
