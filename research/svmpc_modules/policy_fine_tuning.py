"""Fine-tune the DeepReach value on the lookahead policy's value labels (MPC-guided DeepReach).

The PDE-trained value is optimistic exactly where it would matter, beyond the
braking set: there 67-74% of the states it calls safe fail under every policy
we tried (docs/learned_value.md).  Fine-tuning adds a supervised term at the
trained time-to-go T towards the labels y of
:mod:`~svmpc.safety.learned.lookahead_policy`:

    loss = mean |HJ residual|  +  mean relu(V_b - V)  +  w * mean rho_q(y - V(x, T)),

with rho_q the pinball (quantile) loss, rho_q(e) = max(q e, (q - 1) e): with
q < 1/2 an over-estimate (V > y, a state called safer than the policy keeps it)
costs (1 - q) / q times more than an under-estimate, so V(., T) fits a low
quantile of the label -- what verification, which punishes every optimistic
state, needs.

The first two terms are the DeepReach training's (states uniform over the box,
tau uniform in [0, T]); the label term pulls V(., T) towards the value that the
lookahead policy actually reaches, so {V(., T) >= delta} becomes a set that the
policy keeps safe -- which is what the verification then tests on the true
dynamics.  The label pool mixes uniform box states with a *band*: states whose
braking value is slightly negative while every joint's own range value is
positive (the cylinder, not a joint limit, decides them).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
import optax

from svmpc.errors import ConfigError
from svmpc.safety.learned.arm_hj_residual import ArmSafetySpec, braking_value, failure_value, hj_residual, structured_bound
from svmpc.safety.learned.lookahead_policy import policy_value_labels
from svmpc.safety.learned.network import Params
from svmpc.safety.learned.training import iterations_for_budget, sample_states
from svmpc.safety.learned.value_model import ValueModel

Progress = Callable[[str, int, int], None]


@dataclass(frozen=True)
class FineTuningConfig:
    """Label pool, loss weights and budget of one fine-tuning run."""

    minutes: float = 20.0
    seed: int = 0
    box_labels: int = 20_000
    band_labels: int = 60_000
    band_low: float = -0.2  # V_b range of the band
    band_high: float = 0.02
    label_steps: int = 40  # control steps of each label rollout (0.4 s at 10 ms)
    label_weight: float = 10.0
    label_quantile: float = 0.1  # pinball loss: over-estimates cost (1 - q) / q times more
    batch_size: int = 1024
    label_batch_size: int = 1024
    learning_rate: float = 2e-4
    final_learning_rate: float = 2e-6
    max_iterations: int | None = None


@dataclass(frozen=True)
class LabelPool:
    """States and their lookahead-policy labels."""

    states: np.ndarray
    labels: np.ndarray
    band_count: int
    seconds: float


def band_states(spec: ArmSafetySpec, count: int, low: float, high: float, rng: np.random.Generator,
                chunk: int = 16_384, max_draws: int = 20_000_000) -> np.ndarray:
    """States uniform over {low <= V_b < high, structured bound B(x, T) > 0} (rejection from the box)."""
    braking = jax.jit(jax.vmap(lambda x: braking_value(spec, x)))
    bound = jax.jit(jax.vmap(lambda x: structured_bound(spec, x, jnp.float32(1.0))))
    lo, hi = spec.state_box()
    kept, total, draws = [], 0, 0
    while total < count:
        if draws >= max_draws:
            raise ConfigError(f"the label band [{low}, {high}) is too thin: {total} of {count} states in {draws} draws")
        x = rng.uniform(lo, hi, size=(chunk, lo.size)).astype(np.float32)
        vb = np.asarray(braking(jnp.asarray(x)))
        b = np.asarray(bound(jnp.asarray(x)))
        mask = (vb >= low) & (vb < high) & (b > 0.0)
        kept.append(x[mask])
        total += int(mask.sum())
        draws += chunk
    return np.concatenate(kept)[:count].astype(np.float64)


def build_label_pool(spec: ArmSafetySpec, config: FineTuningConfig, control_dt: float,
                     progress: Progress | None = None) -> LabelPool:
    """Uniform box states plus band states, labelled by the lookahead policy on the model."""
    start = time.perf_counter()
    rng = np.random.default_rng(config.seed)
    lo, hi = spec.state_box()
    box = rng.uniform(lo, hi, size=(config.box_labels, lo.size))
    band = band_states(spec, config.band_labels, config.band_low, config.band_high, rng)
    states = np.concatenate([box, band])
    labels = policy_value_labels(spec, states, control_dt, config.label_steps, progress=progress)
    return LabelPool(states, labels, band.shape[0], time.perf_counter() - start)


def make_fine_tuning_loss(model: ValueModel, label_weight: float, quantile: float = 0.5) -> Callable:
    """loss(params, X, tau, X_l, y) -> (total, (residual, hinge, label L1)); the label term is the pinball loss."""
    spec = model.spec
    horizon = jnp.float32(model.horizon)
    braking = jax.vmap(lambda x: braking_value(spec, x))

    def loss(params: Params, states, taus, label_states, labels):
        value_fn = lambda x, tau: model.value(params, x, tau)  # noqa: E731
        residual_fn = hj_residual(value_fn, lambda x: failure_value(spec, x), jnp.asarray(spec.a_lower), jnp.asarray(spec.a_upper))
        residual = jnp.mean(jnp.abs(jax.vmap(residual_fn)(states, taus)))
        predicted = jax.vmap(lambda x: value_fn(x, horizon))(label_states)
        hinge = jnp.mean(jax.nn.relu(braking(label_states) - predicted))
        error = labels - predicted
        pinball = jnp.mean(jnp.maximum(quantile * error, (quantile - 1.0) * error))
        label = jnp.mean(jnp.abs(error))
        return residual + hinge + label_weight * pinball, (residual, hinge, label)

    return loss


@dataclass(frozen=True)
class FineTuningResult:
    """Parameters and the figures the manifest reports."""

    params: Params
    iterations: int
    seconds: float
    initial_losses: dict[str, float]
    final_losses: dict[str, float]
    label_pool: dict[str, float]
    config: FineTuningConfig

    def summary(self, base_sha256: str, base_command: str) -> dict:
        """JSON-ready figures of the run, including what it started from."""
        return {
            "fine_tuned_from": {"params_sha256": base_sha256, "command": base_command},
            "iterations": self.iterations,
            "training_seconds": round(self.seconds, 1),
            "initial_losses": self.initial_losses,
            "final_losses": self.final_losses,
            "label_pool": self.label_pool,
            "config": asdict(self.config),
            "device": str(jax.devices()[0]),
        }


def fine_tune(model: ValueModel, params: Params, pool: LabelPool, config: FineTuningConfig,
              progress: Progress | None = None) -> FineTuningResult:
    """Adam on the fine-tuning loss within ``config.minutes`` (or ``max_iterations``)."""
    if config.minutes <= 0 or pool.states.shape[0] < 1:
        raise ConfigError("fine-tuning needs minutes > 0 and a non-empty label pool")
    start = time.perf_counter()
    deadline = start + 60.0 * config.minutes
    spec = model.spec
    if not 0.0 < config.label_quantile < 1.0:
        raise ConfigError(f"label_quantile must be in (0, 1), got {config.label_quantile}")
    loss_fn = make_fine_tuning_loss(model, config.label_weight, config.label_quantile)
    xs = jnp.asarray(pool.states, jnp.float32)
    ys = jnp.asarray(pool.labels, jnp.float32)
    key = jax.random.PRNGKey(config.seed)

    def build(total: int):
        schedule = optax.cosine_decay_schedule(config.learning_rate, max(total, 1), config.final_learning_rate / config.learning_rate)
        optimizer = optax.adam(schedule)

        @jax.jit
        def step(params, opt_state, key):
            k1, k2, k3 = jax.random.split(key, 3)
            states = sample_states(k1, spec, config.batch_size)
            taus = jax.random.uniform(k2, (config.batch_size,), maxval=model.horizon)
            idx = jax.random.randint(k3, (config.label_batch_size,), 0, xs.shape[0])
            (total_loss, parts), grads = jax.value_and_grad(loss_fn, has_aux=True)(params, states, taus, xs[idx], ys[idx])
            updates, opt_state = optimizer.update(grads, opt_state, params)
            return optax.apply_updates(params, updates), opt_state, total_loss, parts

        return optimizer, step

    evaluate = jax.jit(loss_fn)
    k_eval = jax.random.fold_in(key, 99)
    initial = _losses(evaluate, params, spec, model, xs, ys, k_eval)
    probe_opt, probe_step = build(1000)
    probe_state = probe_opt.init(params)
    total = iterations_for_budget(
        lambda i: probe_step(params, probe_state, key if i < 0 else jax.random.fold_in(key, i)),
        deadline, 20.0, config.max_iterations)
    optimizer, step = build(total)
    opt_state = optimizer.init(params)
    done = 0
    for it in range(total):
        params, opt_state, _, _ = step(params, opt_state, jax.random.fold_in(key, 1000 + it))
        done = it + 1
        if progress is not None and (it % 50 == 0 or it == total - 1):
            progress("fine-tuning", done, total)
        if time.perf_counter() > deadline:
            break
    final = _losses(evaluate, params, spec, model, xs, ys, k_eval)
    labels = pool.labels
    pool_summary = {
        "states": int(labels.size), "band_states": int(pool.band_count), "seconds": round(pool.seconds, 1),
        "label_nonnegative_fraction": float((labels >= 0).mean()),
        "band_label_nonnegative_fraction": float((labels[-pool.band_count:] >= 0).mean()) if pool.band_count else float("nan"),
    }
    return FineTuningResult(params, done, time.perf_counter() - start, initial, final, pool_summary, config)


def _losses(evaluate, params, spec, model, xs, ys, key) -> dict[str, float]:
    """Losses on a fixed evaluation batch (4,096 box states and 4,096 pool labels)."""
    k1, k2, k3 = jax.random.split(key, 3)
    states = sample_states(k1, spec, 4096)
    taus = jax.random.uniform(k2, (4096,), maxval=model.horizon)
    idx = jax.random.randint(k3, (4096,), 0, xs.shape[0])
    total, (res, hinge, label) = evaluate(params, states, taus, xs[idx], ys[idx])
    return {"loss": float(total), "residual": float(res), "hinge": float(hinge), "label_l1": float(label)}
