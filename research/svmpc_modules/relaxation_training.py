"""Training the relaxation field c_theta on plan-then-brake labels.

Labels: ``states`` states uniform over E_cmax = {0 < r(x) <= c_max} (the braking set's
shell whose braking path misses the cylinder by at most c_max, every joint able to stop
in range), each labelled saved when the plan-then-brake policy's plan value y_h(x) >= 0
on the double-integrator model (:mod:`~svmpc.safety.learned.plan_policy`, ~6 ms a state
batched on this CPU).  A seeded stream of its own, never the verification's.  The labels
are cached in ``cache/`` (keyed by the safety hash, seed and count).

Fit: the logit of "saved" is (c_theta(x) - r(x)) / T, logistic loss, AdamW, a held-out
share reported.  The report compares, on the held-out states, how many states the
field's sets {c_theta - r >= s} admit before their share of unsaved states passes a
few rates, against the constant relaxation's sets {r <= c}: the figure that decides
whether learning adds anything to the verified extension.
"""

from __future__ import annotations

import io
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np
import optax

from svmpc.atomic_files import write_bytes_atomic
from svmpc.config.kuka_scenario import KukaScenario
from svmpc.safety.learned.arm_hj_residual import ArmSafetySpec, braking_path_features
from svmpc.safety.learned.braking_extension import BatchBrakingValue, sample_extension
from svmpc.safety.learned.lookahead_policy import padded_map
from svmpc.safety.learned.plan_policy import PlanValues
from svmpc.safety.learned.relaxation_field import RelaxationField, field_from_features

LABEL_STREAM = 0x5E1A  # the labels' own draws
LABEL_CACHE_DIR = Path("cache")  # the main job's cache folder (relative to the working directory)
UNSAVED_RATES = (0.002, 0.003, 0.005, 0.01)
Progress = Callable[[str, int, int], None]


@dataclass(frozen=True)
class RelaxationTrainingConfig:
    """Label count and stream, the field's bound and temperature, the network and the optimiser."""

    states: int = 48_000
    held_out: int = 8_000
    seed: int = 0
    c_max: float = 0.06
    temperature: float = 0.002
    width: int = 32
    depth: int = 2
    iterations: int = 4_000
    batch: int = 1_024
    learning_rate: float = 3e-3
    weight_decay: float = 1e-3


@dataclass(frozen=True)
class RelaxationLabels:
    """States of E_cmax, the relaxation each needs, their plan values and features."""

    states: np.ndarray
    needed: np.ndarray
    plan_value: np.ndarray
    features: np.ndarray

    @property
    def saved(self) -> np.ndarray:
        return self.plan_value >= 0.0


def label_cache_path(scenario: KukaScenario, config: RelaxationTrainingConfig, cache_dir: Path) -> Path:
    return cache_dir / f"kuka-relaxation-labels-{scenario.safety_hash()[:16]}-s{config.seed}-n{config.states}.npz"


def relaxation_labels(scenario: KukaScenario, spec: ArmSafetySpec, config: RelaxationTrainingConfig,
                      cache_dir: Path | None = None, progress: Progress | None = None) -> RelaxationLabels:
    """Sample and label (or load the cached labels of) ``config.states`` states of E_cmax."""
    path = None if cache_dir is None else label_cache_path(scenario, config, cache_dir)
    if path is not None and path.is_file():
        cached = _read_cached_labels(path, config.states)
        if cached is not None:
            return cached
    rng = np.random.default_rng([config.seed, LABEL_STREAM])
    braking = BatchBrakingValue(spec)
    plans = PlanValues(spec, scenario.task.time_step)
    features = jax.jit(jax.vmap(lambda s: braking_path_features(spec, s)))
    xs, rs, ys = [], [], []
    block = 4_096
    for start in range(0, config.states, block):
        n = min(block, config.states - start)
        x, r = sample_extension(braking, spec, config.c_max, n, rng, max_draws=50_000_000)
        y, _ = plans(x)
        xs.append(x), rs.append(r), ys.append(y)
        if progress is not None:
            progress("labels", start + n, config.states)
    x = np.concatenate(xs)
    labels = RelaxationLabels(x, np.concatenate(rs), np.concatenate(ys),
                              padded_map(features, x.astype(np.float32)))
    if path is not None:
        buffer = io.BytesIO()
        np.savez(buffer, states=labels.states, needed=labels.needed, plan_value=labels.plan_value,
                 features=labels.features)
        write_bytes_atomic(path, buffer.getvalue())
    return labels


def _logistic_loss(layers, mean, std, c_max, temperature, features, needed, saved):
    c = jax.vmap(lambda f: field_from_features(layers, mean, std, c_max, f))(features)
    return jnp.mean(optax.sigmoid_binary_cross_entropy((c - needed) / temperature, saved))


def train_field(labels: RelaxationLabels, config: RelaxationTrainingConfig,
                progress: Progress | None = None) -> tuple[RelaxationField, dict[str, Any]]:
    """Fit c_theta on all but ``held_out`` labels; the field and a report (losses, admitted counts, seconds)."""
    start = time.perf_counter()
    n = labels.states.shape[0]
    if n <= config.held_out + config.batch:
        raise ValueError(f"need more than {config.held_out + config.batch} labels, got {n}")
    order = np.random.default_rng([config.seed, LABEL_STREAM, 1]).permutation(n)
    test, train = order[: config.held_out], order[config.held_out:]
    f = labels.features.astype(np.float32)
    mean, std = f[train].mean(0), f[train].std(0) + 1e-6
    r = labels.needed.astype(np.float32)
    t = labels.saved.astype(np.float32)
    key = jax.random.PRNGKey(config.seed)
    sizes = [f.shape[1]] + [config.width] * config.depth + [1]
    layers = []
    for n_in, n_out in zip(sizes[:-1], sizes[1:]):
        key, sub = jax.random.split(key)
        layers.append((jax.random.normal(sub, (n_in, n_out)) * np.sqrt(1.0 / n_in), jnp.zeros(n_out)))
    layers = tuple(layers)
    optimiser = optax.adamw(optax.cosine_decay_schedule(config.learning_rate, config.iterations, 0.01),
                            weight_decay=config.weight_decay)
    state = optimiser.init(layers)
    mean_j, std_j = jnp.asarray(mean), jnp.asarray(std)

    def loss(layers, fb, rb, tb):
        return _logistic_loss(layers, mean_j, std_j, config.c_max, config.temperature, fb, rb, tb)

    @jax.jit
    def update(layers, state, fb, rb, tb):
        value, grads = jax.value_and_grad(loss)(layers, fb, rb, tb)
        updates, state = optimiser.update(grads, state, layers)
        return optax.apply_updates(layers, updates), state, value

    rng = np.random.default_rng([config.seed, LABEL_STREAM, 2])
    for i in range(config.iterations):
        idx = train[rng.integers(0, train.size, config.batch)]
        layers, state, _ = update(layers, state, f[idx], r[idx], t[idx])
        if progress is not None and (i + 1) % 100 == 0:
            progress("fit", i + 1, config.iterations)
    field = RelaxationField(tuple((np.asarray(w), np.asarray(b)) for w, b in layers), mean, std, config.c_max,
                            config.temperature)
    c_test = np.asarray(jax.vmap(lambda z: field_from_features(layers, mean_j, std_j, config.c_max, z))(f[test]))
    saved_test = labels.saved[test]
    report = {
        "config": asdict(config),
        "labels": int(n), "saved_share": float(labels.saved.mean()),
        "loss_train": float(loss(layers, f[train], r[train], t[train])),
        "loss_held_out": float(loss(layers, f[test], r[test], t[test])),
        "held_out_admitted": {
            "states": int(config.held_out),
            "field": admitted_counts(c_test - labels.needed[test], saved_test),
            "constant": admitted_counts(-labels.needed[test], saved_test),
        },
        "seconds": round(time.perf_counter() - start, 1),
    }
    return field, report


def admitted_counts(score: np.ndarray, saved: np.ndarray) -> dict[str, int]:
    """For each rate in UNSAVED_RATES: the most top-``score`` states whose unsaved share stays <= rate."""
    order = np.argsort(-score)
    unsaved_share = np.cumsum(~saved[order]) / np.arange(1, score.size + 1)
    out = {}
    for rate in UNSAVED_RATES:
        ok = np.flatnonzero(unsaved_share <= rate)
        out[f"{rate:g}"] = int(ok.max() + 1) if ok.size else 0
    return out


def _read_cached_labels(path: Path, count: int) -> RelaxationLabels | None:
    """The cached labels at ``path``, or None (then they are recomputed) when the file is unreadable or wrong."""
    try:
        with np.load(path, allow_pickle=False) as data:
            labels = RelaxationLabels(*(np.array(data[key]) for key in ("states", "needed", "plan_value", "features")))
    except (OSError, ValueError, KeyError, EOFError):
        return None
    arrays = (labels.states, labels.needed, labels.plan_value, labels.features)
    if any(a.shape[:1] != (count,) or a.dtype.kind != "f" or np.any(np.isnan(a)) for a in arrays):
        return None  # (needed is +inf where no relaxation up to c_max saves a state: allowed)
    if not np.all(np.isfinite(labels.states)):
        return None
    return labels
