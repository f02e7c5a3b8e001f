"""A learned relaxation field for the braking value's cylinder term: c_theta(x) in place of a constant c.

The verified braking extension (:mod:`~svmpc.safety.learned.braking_extension`) relaxes
V_b's cylinder term by one constant c.  How far a short plan can steer the braking path
around the cylinder depends on the state, though: when along the path the end effector
comes closest, how fast it moves, how much sideways reach the joints have there.  The
field is a small network of those braking-path features
(:func:`~svmpc.safety.learned.arm_hj_residual.braking_path_features`),

    c_theta(x) = c_max sigmoid(NN(normalised features(x))),

trained so that (c_theta(x) - r(x)) / T is the logit of "the plan-then-brake policy
saves x", r(x) the relaxation x needs (:mod:`~svmpc.safety.learned.relaxation_training`).
Its extension of the braking set is E_level = {0 < r(x) <= clip(c_theta(x) + level, 0, c_max)}
for a verified (usually negative) offset ``level``; the constant extension is the zero
field, whose offset is c itself.

Stored as one JSON file (about 1,500 weights), tied to the scenario's safety hash.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from svmpc.config.input_files import read_json_record
from svmpc.config.kuka_scenario import KukaScenario
from svmpc.config.limits import MAX_RECORD_FILE_BYTES
from svmpc.errors import ArtifactError
from svmpc.safety.learned.arm_hj_residual import BRAKING_PATH_FEATURES, ArmSafetySpec, braking_path_features
from svmpc.safety.learned.checkpoint import atomic_write_json, software_versions
from svmpc.safety.learned.lookahead_policy import padded_map
from svmpc.systems.kuka_iiwa import NX

FORMAT = "svmpc-braking-relaxation-field"
FIELD_PATH = Path(__file__).parent / "checkpoints" / "kuka_relaxation_field.json"


@dataclass(frozen=True)
class RelaxationField:
    """A relaxation field: GELU MLP weights, feature normalisation, bound c_max (m) and logit temperature T (m).

    ``layers`` empty is the zero field (the constant extension).
    """

    layers: tuple[tuple[np.ndarray, np.ndarray], ...]
    feature_mean: np.ndarray
    feature_std: np.ndarray
    c_max: float
    temperature: float

    def __post_init__(self) -> None:  # float32 throughout, so the hash survives a save and load
        object.__setattr__(self, "layers", tuple((np.asarray(w, np.float32), np.asarray(b, np.float32))
                                                 for w, b in self.layers))
        object.__setattr__(self, "feature_mean", np.asarray(self.feature_mean, np.float32))
        object.__setattr__(self, "feature_std", np.asarray(self.feature_std, np.float32))
        object.__setattr__(self, "c_max", float(self.c_max))
        object.__setattr__(self, "temperature", float(self.temperature))

    @classmethod
    def zero(cls, c_max: float) -> "RelaxationField":
        """c(x) = 0 everywhere: the constant extension's field."""
        n = len(BRAKING_PATH_FEATURES)
        return cls((), np.zeros(n), np.ones(n), float(c_max), 1.0)

    @property
    def is_zero(self) -> bool:
        return not self.layers

    def params_sha256(self) -> str:
        """Hash of the weights and normalisation (what a verification record is tied to)."""
        return hashlib.sha256(json.dumps(self._arrays(), sort_keys=True).encode()).hexdigest()

    def _arrays(self) -> dict[str, Any]:
        return {"layers": [[np.asarray(w).tolist(), np.asarray(b).tolist()] for w, b in self.layers],
                "feature_mean": np.asarray(self.feature_mean).tolist(),
                "feature_std": np.asarray(self.feature_std).tolist(),
                "c_max": self.c_max, "temperature": self.temperature}


def field_from_features(layers, mean, std, c_max: float, features: jnp.ndarray) -> jnp.ndarray:
    """c_theta for one feature vector (traceable; ``layers`` as JAX arrays)."""
    if not layers:
        return jnp.zeros((), features.dtype)
    h = (features - mean) / std
    for w, b in layers[:-1]:
        h = jax.nn.gelu(h @ w + b)
    w, b = layers[-1]
    return c_max * jax.nn.sigmoid((h @ w + b)[0])


def field_value(field: RelaxationField, spec: ArmSafetySpec, x: jnp.ndarray) -> jnp.ndarray:
    """c_theta(x) for one state (traceable)."""
    layers = tuple((jnp.asarray(w, x.dtype), jnp.asarray(b, x.dtype)) for w, b in field.layers)
    return field_from_features(layers, jnp.asarray(field.feature_mean, x.dtype),
                               jnp.asarray(field.feature_std, x.dtype), field.c_max,
                               braking_path_features(spec, x))


class FieldEvaluator:
    """c_theta for many states (float32, padded blocks) and, for one state, its value and gradient."""

    def __init__(self, field: RelaxationField, spec: ArmSafetySpec) -> None:
        self.field = field
        one = lambda x: field_value(field, spec, x)  # noqa: E731
        self._batch = jax.jit(jax.vmap(one))
        self._with_grad = jax.jit(jax.value_and_grad(one))

    def __call__(self, states: np.ndarray) -> np.ndarray:
        """c_theta (n,)."""
        x = np.asarray(states, np.float32).reshape(-1, NX)
        if self.field.is_zero:
            return np.zeros(x.shape[0])
        return padded_map(self._batch, x)

    def value_and_gradient(self, state: np.ndarray) -> tuple[float, np.ndarray]:
        """c_theta(x) and dc/dx at one state (float64 out)."""
        if self.field.is_zero:
            return 0.0, np.zeros(NX)
        value, grad = self._with_grad(jnp.asarray(np.asarray(state, np.float32).reshape(NX)))
        return float(value), np.asarray(grad, float)


def save_field(field: RelaxationField, scenario: KukaScenario, training: dict[str, Any], command: str,
               path: Path = FIELD_PATH) -> Path:
    """Write the field (atomic JSON) with its manifest, tied to the scenario's safety hash."""
    record = {"format": FORMAT, "command": command, "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
              "scenario_name": scenario.name, "safety_hash": scenario.safety_hash(),
              "features": list(BRAKING_PATH_FEATURES), "params_sha256": field.params_sha256(),
              "software": software_versions(), "training": training, **field._arrays()}
    atomic_write_json(path, record)
    return path


def load_field(scenario: KukaScenario, path: Path = FIELD_PATH) -> tuple[RelaxationField, dict[str, Any]]:
    """The field and its manifest; ArtifactError if missing, corrupt, or made for another scenario."""
    if not path.is_file():
        raise ArtifactError(f"{path}: no relaxation field; run 'svmpc value kuka-relaxation --train'")
    record = read_json_record(path, "relaxation field", MAX_RECORD_FILE_BYTES, ArtifactError)
    try:
        if record.get("format") != FORMAT:
            raise ValueError("not a relaxation-field file")
        field = RelaxationField(tuple((w, b) for w, b in record["layers"]), record["feature_mean"],
                                record["feature_std"], record["c_max"], record["temperature"])
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ArtifactError(f"{path}: unreadable relaxation field ({err})") from None
    if record.get("safety_hash") != scenario.safety_hash():
        raise ArtifactError(f"{path}: made for another scenario (safety hash differs); "
                            "run 'svmpc value kuka-relaxation --train' for this one")
    if field.params_sha256() != record.get("params_sha256"):
        raise ArtifactError(f"{path}: weights do not match their recorded hash (edited or corrupt)")
    return field, record
