"""DeepReach-style training of a safety value function (JAX + optax), for any LearnedValueProblem.

Each iteration draws states uniformly over the problem's state box and times-to-go
tau uniformly in [0, tau_max], where tau_max grows linearly from 0 to the
horizon over the first ``curriculum_fraction`` of the iterations (the time
curriculum).  The loss is the mean absolute HJ residual plus, where the problem has
a certified lower bound L (the arm's braking value V_b: braking is one admissible
policy), a hinge ``relu(L(x) - V(x, tau))`` on a precomputed pool: a correct
one-sided label at every time-to-go (MPC-guided DeepReach uses rollouts the same way).  The budget is wall time: the iteration count is
fixed after timing the first iterations, and training stops at the deadline.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
import optax

from svmpc.errors import ConfigError
from svmpc.safety.learned import network
from svmpc.safety.learned.network import NetworkConfig, Params
from svmpc.safety.learned.problem import LearnedValueProblem, hj_residual
from svmpc.safety.learned.value_model import ValueModel


@dataclass(frozen=True)
class TrainingConfig:
    """Hyper-parameters and budget of one training run."""

    minutes: float = 30.0
    seed: int = 0
    width: int = 128
    depth: int = 3
    omega0: float = 5.0
    horizon: float = 1.0
    batch_size: int = 1024
    label_batch_size: int = 512
    label_pool: int = 50_000
    learning_rate: float = 1e-3
    final_learning_rate: float = 2e-5
    curriculum_fraction: float = 0.5
    hinge_weight: float = 1.0
    max_iterations: int | None = None
    log_every: int = 50

    def network_config(self, state_dim: int) -> NetworkConfig:
        return NetworkConfig(input_dim=state_dim + 1, width=self.width, depth=self.depth, omega0=self.omega0)


@dataclass(frozen=True)
class TrainingResult:
    """Parameters and the figures the manifest reports."""

    params: Params
    model: ValueModel
    iterations: int
    seconds: float
    final_losses: dict[str, float]
    initial_losses: dict[str, float]
    time_level_change: dict[str, float]
    loss_log: tuple[dict[str, float], ...]
    config: TrainingConfig

    def summary(self) -> dict:
        """JSON-ready figures of the run."""
        return {
            "iterations": self.iterations,
            "training_seconds": round(self.seconds, 1),
            "initial_losses": self.initial_losses,
            "final_losses": self.final_losses,
            "time_level_change": self.time_level_change,
            "config": asdict(self.config),
            "device": str(jax.devices()[0]),
        }


def sample_states(key: jax.Array, problem: LearnedValueProblem, count: int) -> jnp.ndarray:
    """Uniform samples over the problem's state box."""
    lo, hi = problem.state_box()
    return jax.random.uniform(key, (count, lo.size), minval=jnp.asarray(lo), maxval=jnp.asarray(hi))


def lower_bound_labels(problem: LearnedValueProblem, states: jnp.ndarray, chunk: int = 8192) -> jnp.ndarray:
    """The problem's certified lower bound at each state (batched JAX; zeros without one, unused)."""
    if problem.lower_bound is None:
        return jnp.zeros(states.shape[0])
    fn = jax.jit(jax.vmap(problem.lower_bound))
    return jnp.concatenate([fn(states[i : i + chunk]) for i in range(0, states.shape[0], chunk)])


def make_loss(model: ValueModel, hinge_weight: float) -> Callable:
    """loss(params, X, tau, X_b, tau_b, L) -> (total, (residual, hinge)); no hinge without a lower bound."""
    weight = hinge_weight if model.problem.lower_bound is not None else 0.0

    def loss(params, states, taus, label_states, label_taus, labels):
        value_fn = lambda x, tau: model.value(params, x, tau)  # noqa: E731
        residual = jnp.mean(jnp.abs(jax.vmap(hj_residual(model.problem, value_fn))(states, taus)))
        predicted = jax.vmap(value_fn)(label_states, label_taus)
        hinge = jnp.mean(jax.nn.relu(labels - predicted))
        return residual + weight * hinge, (residual, hinge)

    return loss


def time_level_change(model: ValueModel, params: Params, states: jnp.ndarray, step: float = 0.1) -> dict[str, float]:
    """Change of V between the last two time levels, T - step and T, on fixed states."""
    fn = jax.jit(jax.vmap(model.value, in_axes=(None, 0, None)))
    late = fn(params, states, jnp.float32(model.horizon))
    early = fn(params, states, jnp.float32(model.horizon - step))
    diff = np.abs(np.asarray(late - early))
    return {"levels_s": [round(model.horizon - step, 3), model.horizon], "max_abs": float(diff.max()),
            "mean_abs": float(diff.mean()), "p99_abs": float(np.percentile(diff, 99)), "states": int(states.shape[0])}


def iterations_for_budget(probe: Callable[[int], object], deadline: float, reserve_s: float,
                          max_iterations: int | None) -> int:
    """Size an iteration count to a wall-time deadline.

    Warms ``probe`` up with ``probe(-1)`` (compilation), times ``probe(0..4)``,
    and fits 92% of the time left before ``deadline`` (minus ``reserve_s`` for
    the final evaluation), at least 10 and at most ``max_iterations``.
    """
    jax.block_until_ready(probe(-1))
    t0 = time.perf_counter()
    for i in range(5):
        out = probe(i)
    jax.block_until_ready(out)
    per_iter = (time.perf_counter() - t0) / 5
    total = max(int(0.92 * (deadline - time.perf_counter() - reserve_s) / per_iter), 10)
    return total if max_iterations is None else min(total, max_iterations)


def train(
    problem: LearnedValueProblem,
    config: TrainingConfig,
    log_path: Path | None = None,
    progress: bool = True,
) -> TrainingResult:
    """Train V(x, tau) within ``config.minutes`` of wall time (or ``max_iterations``)."""
    if config.minutes <= 0 or config.batch_size < 1:
        raise ConfigError("training needs minutes > 0 and batch_size >= 1")
    start = time.perf_counter()
    model = ValueModel(problem, config.network_config(problem.state_dim), horizon=config.horizon)
    key = jax.random.PRNGKey(config.seed)
    key, k_init, k_pool, k_eval = jax.random.split(key, 4)
    params = network.init_params(model.network, k_init)
    pool = sample_states(k_pool, problem, config.label_pool if problem.lower_bound is not None else 1)
    pool_labels = lower_bound_labels(problem, pool)
    eval_states = sample_states(k_eval, problem, 4096)

    loss_fn = make_loss(model, config.hinge_weight)
    deadline = start + 60.0 * config.minutes

    def build(total: int):
        schedule = optax.cosine_decay_schedule(config.learning_rate, max(total, 1), config.final_learning_rate / config.learning_rate)
        optimizer = optax.adam(schedule)

        @jax.jit
        def step(params, opt_state, key, tau_max):
            k1, k2, k3, k4 = jax.random.split(key, 4)
            states = sample_states(k1, problem, config.batch_size)
            taus = jax.random.uniform(k2, (config.batch_size,), maxval=tau_max)
            idx = jax.random.randint(k3, (config.label_batch_size,), 0, pool.shape[0])
            label_taus = jax.random.uniform(k4, (config.label_batch_size,), maxval=tau_max)
            (total_loss, parts), grads = jax.value_and_grad(loss_fn, has_aux=True)(
                params, states, taus, pool[idx], label_taus, pool_labels[idx]
            )
            updates, opt_state = optimizer.update(grads, opt_state, params)
            return optax.apply_updates(params, updates), opt_state, total_loss, parts

        return optimizer, step

    # Time a few iterations to size the schedule to the budget.
    probe_opt, probe_step = build(1000)
    probe_state = probe_opt.init(params)

    def probe(_: int):
        nonlocal key
        key, sub = jax.random.split(key)
        return probe_step(params, probe_state, sub, jnp.float32(config.horizon))

    total = iterations_for_budget(probe, deadline, 30.0, config.max_iterations)

    optimizer, step = build(total)
    opt_state = optimizer.init(params)
    log: list[dict[str, float]] = []
    handle = open(log_path, "w") if log_path is not None else None
    bar = _progress(progress, total)
    initial: dict[str, float] | None = None
    last: dict[str, float] = {}
    done = 0
    try:
        for it in range(total):
            frac = min(1.0, (it + 1) / max(1.0, config.curriculum_fraction * total))
            tau_max = jnp.float32(max(frac * config.horizon, 1e-3))
            key, sub = jax.random.split(key)
            params, opt_state, total_loss, (res, hinge) = step(params, opt_state, sub, tau_max)
            done = it + 1
            if it % config.log_every == 0 or it == total - 1:
                last = {"iteration": it, "loss": float(total_loss), "residual": float(res), "hinge": float(hinge),
                        "tau_max": float(tau_max), "elapsed_s": round(time.perf_counter() - start, 1)}
                initial = initial or dict(last)
                log.append(last)
                if handle is not None:
                    handle.write(" ".join(f"{k}={v:.6g}" for k, v in last.items()) + "\n")
                    handle.flush()
                if bar is not None:
                    bar[0].update(bar[1], completed=done, description=f"{device_label()}: loss {last['loss']:.4f}")
            if time.perf_counter() > deadline:
                break
    finally:
        if bar is not None:
            bar[0].stop()
        if handle is not None:
            handle.close()
    final = _final_losses(loss_fn, params, problem, pool, pool_labels, config, jax.random.fold_in(key, 7))
    change = time_level_change(model, params, eval_states)
    return TrainingResult(
        params=params, model=model, iterations=done, seconds=time.perf_counter() - start,
        final_losses=final, initial_losses={k: initial[k] for k in ("loss", "residual", "hinge")} if initial else {},
        time_level_change=change, loss_log=tuple(log), config=config,
    )


def _final_losses(loss_fn, params, problem, pool, labels, config, key) -> dict[str, float]:
    """Losses on a fresh, larger batch at the full horizon range."""
    k1, k2, k3 = jax.random.split(key, 3)
    n = 4096
    states = sample_states(k1, problem, n)
    taus = jax.random.uniform(k2, (n,), maxval=config.horizon)
    idx = jax.random.randint(k3, (n,), 0, pool.shape[0])
    total, (res, hinge) = jax.jit(loss_fn)(params, states, taus, pool[idx], taus, labels[idx])
    return {"loss": float(total), "residual": float(res), "hinge": float(hinge)}


def _progress(enabled: bool, total: int):
    if not enabled:
        return None
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    bar.start()
    return bar, bar.add_task(f"training on {device_label()}", total=total)


def device_label() -> str:
    """The JAX device the training runs on (JAX's default: a GPU where one is installed), e.g. ``gpu NVIDIA H100``."""
    device = jax.devices()[0]
    kind = str(getattr(device, "device_kind", ""))
    return device.platform if kind.lower() in ("", device.platform) else f"{device.platform} {kind}"
