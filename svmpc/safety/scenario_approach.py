"""The scenario approach's sample counts and failure-probability bounds (Campi & Garatti; Lin & Bansal 2023).

A level set is checked by rolling out N independently sampled states; with k of
them failing, the probability that a state drawn the same way fails is at most
eps = 1 - BetaInv(beta; N - k, k + 1), with confidence 1 - beta.  With k = 0,
N >= (2/eps)(ln(1/beta) + 1) samples guarantee eps (eps = 0.01, beta = 1e-6:
N = 2,964).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.stats import beta as beta_distribution

from svmpc.errors import ConfigError


def check_eps_beta(eps: float, beta: float) -> None:
    """0 < eps < 1 and 0 < beta < 1, else a ConfigError."""
    if not (0.0 < eps < 1.0 and 0.0 < beta < 1.0):
        raise ConfigError(f"need 0 < eps < 1 and 0 < beta < 1, got eps={eps}, beta={beta}")


def required_samples(eps: float, beta: float) -> int:
    """Smallest N with N >= (2/eps)(ln(1/beta) + 1) (zero-violation form)."""
    check_eps_beta(eps, beta)
    return int(math.ceil((2.0 / eps) * (-math.log(beta) + 1.0) - 1e-9))  # -log: 1 / beta overflows below 1e-308


def epsilon_bound(samples: int | np.ndarray, violations: int | np.ndarray, beta: float) -> np.ndarray | float:
    """eps = 1 - BetaInv(beta; N - k, k + 1): the failure-probability bound at confidence 1 - beta."""
    n = np.asarray(samples, dtype=float)
    k = np.asarray(violations, dtype=float)
    if np.any(k < 0) or np.any(k > n) or np.any(n < 1):
        raise ConfigError("epsilon_bound needs 0 <= k <= N and N >= 1")
    safe_a = np.where(n - k > 0, n - k, 1.0)
    eps = np.where(n - k > 0, 1.0 - beta_distribution.ppf(beta, safe_a, k + 1.0), 1.0)
    return float(eps) if eps.ndim == 0 else eps
