"""Can a network learn which states beyond the arm's braking set the lookahead policy saves?

The verifiable extension of the braking set is where the lookahead policy's rollout value y is
positive (docs/learned_value.md).  This script asks whether y is *learnable* from the state at the
data scale this CPU affords: it samples ``--states`` fresh band states (-0.1 <= V_b < 0, every
joint's own range value positive; seeded stream, never the fine-tuning's), labels them exactly with
the lookahead rollout (40 steps, double-integrator model), holds out a quarter, and fits two small
JAX networks on the rest:

* a *residual value* V_b(x) + 0.01 softplus(NN(x, V_b)) regressed on max(y, -0.02) (MSE);
* a *classifier* NN(x, V_b) of y >= ``--margin`` (logistic loss).

``--labels plan`` labels with the plan-then-brake policy's plan value instead (15-step optimised
plans, ~16 ms per state).

It prints the held-out ranking quality (AUC) of each, against V_b alone, and the label purity of
their top-scored states: a verifiable extension needs a top set whose states are almost all saved
(failure rate <= eps / 10 = 0.1% for eps = 0.01).

    python benchmarks/kuka_label_learnability.py [--states 30000] [--seed 11] [--iterations 8000] [--labels plan]

About 7 minutes on the 2-core CPU (labels ~5.5 min, fits ~1 min).
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax
from scipy.stats import rankdata

from svmpc.config.kuka_scenario import load_kuka_scenario
from svmpc.safety.learned.arm_hj_residual import ArmSafetySpec, braking_value
from svmpc.safety.learned.lookahead_policy import policy_value_labels
from svmpc.safety.learned.policy_fine_tuning import band_states

LEARNABILITY_STREAM = 0x1EA5  # this probe's own draws


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--states", type=int, default=30_000)
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--iterations", type=int, default=8_000)
    parser.add_argument("--width", type=int, default=128)
    parser.add_argument("--margin", type=float, default=0.001)
    parser.add_argument("--labels", choices=("lookahead", "plan"), default="lookahead",
                        help="label policy: the one-step braking lookahead or the plan-then-brake plan value")
    args = parser.parse_args()

    scenario = load_kuka_scenario()
    spec = ArmSafetySpec.from_scenario(scenario)
    rng = np.random.default_rng([args.seed, LEARNABILITY_STREAM])
    start = time.perf_counter()
    x = band_states(spec, args.states, -0.1, 0.0, rng)
    if args.labels == "plan":
        from svmpc.safety.learned.plan_policy import PlanValues

        y, _ = PlanValues(spec, scenario.task.time_step)(x)
    else:
        y = policy_value_labels(spec, x, scenario.task.time_step, 40)
    print(f"{args.states} band states, {args.labels} labels in {time.perf_counter() - start:.0f} s (seed {args.seed}); "
          f"y >= 0 on {100 * (y >= 0).mean():.1f}%, y >= {args.margin:g} on {100 * (y >= args.margin).mean():.1f}%")

    vb = np.asarray(jax.jit(jax.vmap(lambda s: braking_value(spec, s)))(jnp.asarray(x, jnp.float32)), float)
    lo, hi = spec.state_box()
    features = np.concatenate([(x - (lo + hi) / 2) / ((hi - lo) / 2), 10.0 * vb[:, None]], axis=1).astype(np.float32)
    order = rng.permutation(x.shape[0])
    test, train = order[: x.shape[0] // 4], order[x.shape[0] // 4:]

    target = np.maximum(y, -0.02).astype(np.float32)
    residual = fit(features, target, vb, train, args, kind="residual")
    labels = (y >= args.margin).astype(np.float32)
    classifier = fit(features, labels, vb, train, args, kind="classifier")

    yt = y[test]
    print(f"\nheld out: {test.size} states")
    print(f"| score | AUC (y >= 0) | AUC (y >= {args.margin:g}) | y < {args.margin:g} in top 5% | top 10% | top 20% |")
    print("|---|---|---|---|---|---|")
    for name, score in (("V_b alone", vb[test]), ("residual value", residual.predict(features[test], vb[test])),
                        ("classifier", classifier.predict(features[test], vb[test]))):
        top = np.argsort(-score)
        purity = [100 * (yt[top[: int(f * test.size)]] < args.margin).mean() for f in (0.05, 0.1, 0.2)]
        print(f"| {name} | {auc(yt >= 0, score):.3f} | {auc(yt >= args.margin, score):.3f} | "
              + " | ".join(f"{p:.1f}%" for p in purity) + " |")
    print(f"\nclassifier logistic loss: train {classifier.loss(features[train], labels[train], vb[train]):.3f}, "
          f"held out {classifier.loss(features[test], labels[test], vb[test]):.3f}")
    print(f"residual value MSE (x1e4): train {residual.loss(features[train], target[train], vb[train]):.3f}, "
          f"held out {residual.loss(features[test], target[test], vb[test]):.3f}")


class Fit:
    """A trained GELU MLP with its prediction and loss."""

    def __init__(self, params, kind: str) -> None:
        self.params, self.kind = params, kind

    def predict(self, z: np.ndarray, vb: np.ndarray) -> np.ndarray:
        return np.asarray(_score(self.params, jnp.asarray(z), jnp.asarray(vb, jnp.float32), self.kind))

    def loss(self, z: np.ndarray, t: np.ndarray, vb: np.ndarray) -> float:
        return float(_loss(self.params, jnp.asarray(z), jnp.asarray(vb, jnp.float32), jnp.asarray(t), self.kind))


def _net(params, z: jnp.ndarray) -> jnp.ndarray:
    for w, b in params[:-1]:
        z = jax.nn.gelu(z @ w + b)
    w, b = params[-1]
    return (z @ w + b)[:, 0]


def _score(params, z, vb, kind: str) -> jnp.ndarray:
    out = _net(params, z)
    return vb + 0.01 * jax.nn.softplus(out) if kind == "residual" else out


def _loss(params, z, vb, t, kind: str) -> jnp.ndarray:
    score = _score(params, z, vb, kind)
    if kind == "residual":
        return 1e4 * jnp.mean((t - score) ** 2)
    return jnp.mean(optax.sigmoid_binary_cross_entropy(score, t))


def fit(features: np.ndarray, target: np.ndarray, vb: np.ndarray, train: np.ndarray, args: argparse.Namespace,
        kind: str) -> Fit:
    """Adam (cosine schedule 1e-3 -> 1e-5), batches of 1024, He-initialised 3-layer GELU MLP."""
    key = jax.random.PRNGKey(args.seed)
    sizes = [features.shape[1], args.width, args.width, args.width, 1]
    params = []
    for n_in, n_out in zip(sizes[:-1], sizes[1:]):
        key, sub = jax.random.split(key)
        params.append((jax.random.normal(sub, (n_in, n_out)) * np.sqrt(2.0 / n_in), jnp.zeros(n_out)))
    optimiser = optax.adamw(optax.cosine_decay_schedule(1e-3, args.iterations, 0.01), weight_decay=1e-4)
    state = optimiser.init(params)

    @jax.jit
    def update(params, state, z, v, t):
        value, grads = jax.value_and_grad(_loss)(params, z, v, t, kind)
        updates, state = optimiser.update(grads, state, params)
        return optax.apply_updates(params, updates), state, value

    rng = np.random.default_rng(args.seed)
    z, v, t = features, vb.astype(np.float32), target
    start = time.perf_counter()
    for _ in range(args.iterations):
        idx = train[rng.integers(0, train.size, 1024)]
        params, state, _ = update(params, state, z[idx], v[idx], t[idx])
    print(f"{kind}: {args.iterations} iterations in {time.perf_counter() - start:.0f} s")
    return Fit(params, kind)


def auc(positive: np.ndarray, score: np.ndarray) -> float:
    """Probability that a random positive state scores above a random negative one."""
    ranks = rankdata(score)
    n_pos = int(positive.sum())
    n_neg = positive.size - n_pos
    return float((ranks[positive].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


if __name__ == "__main__":
    main()
