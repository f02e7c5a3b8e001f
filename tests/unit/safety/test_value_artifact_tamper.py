"""Tamper-evident value artifacts: every array is checked against its checksum, every field's type.

Before format 2, shifting the grid bounds or overwriting every value loaded without complaint (the
scenario hash covers the metadata only), and the centre of an obstacle then read as safe.
"""

import json

import numpy as np
import pytest

from svmpc.errors import ArtifactError
from svmpc.safety.scenario_value import load_value as load_value_function
from svmpc.safety.value_artifact import read_value_function, save_value_function


@pytest.fixture(scope="module")
def saved(coarse_dubins_value, tmp_path_factory):
    path = tmp_path_factory.mktemp("artifact") / "v.npz"
    save_value_function(coarse_dubins_value, path)
    return path


def _rewrite(source, target, **changes):
    with np.load(source, allow_pickle=False) as data:
        arrays = {key: data[key] for key in data.files}
    for key, change in changes.items():
        arrays[key] = change(arrays[key])
    with open(target, "wb") as handle:
        np.savez(handle, **arrays)
    return target


def _metadata(edit):
    def change(raw):
        metadata = json.loads(str(raw))
        edit(metadata)
        return np.asarray(json.dumps(metadata))
    return change


def test_untouched_artifact_loads(saved, coarse_dubins_scenario):
    vf = load_value_function(saved, coarse_dubins_scenario)
    assert vf.metadata["format_version"] == 2 and set(vf.metadata["checksums"]) >= {"values", "lower"}


@pytest.mark.parametrize("changes, fragment", [
    ({"values": lambda v: v + np.float32(10.0)}, "array 'values' does not match its checksum"),
    ({"values": lambda v: np.where(np.arange(v.size).reshape(v.shape) == 7, np.float32(3.0), v)}, "values"),
    ({"lower": lambda v: v + 0.5}, "array 'lower' does not match its checksum"),
    ({"upper": lambda v: v * 2.0}, "array 'upper'"),
    ({"periodic": lambda v: ~v}, "array 'periodic'"),
    ({"metadata": _metadata(lambda m: m.pop("checksums"))}, "lacks the checksums"),
    ({"metadata": _metadata(lambda m: m.update(format_version=1))}, "format version 1"),
    ({"metadata": _metadata(lambda m: m.update(safety_hash=7))}, "safety_hash"),
    ({"metadata": lambda raw: np.asarray("[1, 2]")}, "JSON object"),
    ({"metadata": lambda raw: np.asarray("{not json")}, "not valid JSON"),
])
def test_tampered_artifact_is_refused_with_one_line(saved, tmp_path, changes, fragment):
    bad = _rewrite(saved, tmp_path / "bad.npz", **changes)
    with pytest.raises(ArtifactError) as info:
        read_value_function(bad)
    assert fragment in str(info.value) and "\n" not in str(info.value)


def test_consistent_forgery_of_bounds_is_still_refused_for_the_scenario(saved, tmp_path, coarse_dubins_scenario):
    """Bounds shifted and their checksum recomputed: the grid no longer matches the scenario's."""
    from svmpc.safety.value_artifact import array_checksum

    with np.load(saved, allow_pickle=False) as data:
        arrays = {key: data[key] for key in data.files}
    arrays["lower"] = arrays["lower"] + np.array([0.5, 0.0, 0.0, 0.0])  # x shifted by half a metre
    metadata = json.loads(str(arrays["metadata"]))
    metadata["checksums"]["lower"] = array_checksum(arrays["lower"])
    arrays["metadata"] = np.asarray(json.dumps(metadata))
    forged = tmp_path / "forged.npz"
    with open(forged, "wb") as handle:
        np.savez(handle, **arrays)
    read_value_function(forged)  # structurally valid ...
    with pytest.raises(ArtifactError, match="grid does not match"):
        load_value_function(forged, coarse_dubins_scenario)  # ... but not this scenario's grid


def test_text_file_is_not_a_value(tmp_path):
    text = tmp_path / "notes.npz"
    text.write_text("hello\n")
    with pytest.raises(ArtifactError, match="not a value-function file"):
        read_value_function(text)
