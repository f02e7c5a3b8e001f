"""A certified level of a grid value: the smallest delta whose superlevel set {V >= delta} the safe
policy keeps safe on the plant, by the scenario approach.

The first-order grid solution and its multilinear interpolation are optimistic
near the zero level (measured: 0.38 % of the Dubins car's states with V >= 0
fail under the safe policy).  For each candidate delta in increasing order,
N = (2/eps)(ln(1/beta) + 1) states are drawn uniformly from {V >= delta} in the
scenario's sampling box and driven by the HJ safe policy on the study's plant
(zero-order hold over each control period, RK4 substeps, saturated axes
clamped) for the scenario's task duration; the margin l is checked along the
plant's continuous path (RK4's dense output, :mod:`svmpc.systems.dense_path`,
8 points per substep), not only after each control period.  The first delta with no failure is certified: a state drawn
from {V >= delta} fails under the safe policy within the horizon with
probability at most eps, at confidence 1 - beta.  The certificate (delta, eps,
beta, N, every level tried) is stored in the value artifact's metadata.

Uniform states rarely start where SV-MPC's plans end, on the boundary of the set.  So each level
also draws N states from the *band* {delta <= V < delta + band} (default 0.1, in l's unit), the
layer along the boundary where the interpolant is least exact and corners and thin shapes
show; a level is certified only if neither draw has a failure.  Each draw bounds the failure
probability of its own distribution by eps at confidence 1 - beta; both hold together at
confidence 1 - 2 beta (union bound).

For a robust value (a scenario with a ``[disturbance]``) the plant also applies
the worst-case disturbance of the full bound, the minimiser of grad V . d, so
the certificate holds against that adversary.
"""

from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from svmpc.config.limits import MAX_CHECK_SAMPLES
from svmpc.errors import ConfigError, ConvergenceError
from svmpc.safety.grid_value_function import GridValueFunction
from svmpc.safety.scenario_approach import check_eps_beta, epsilon_bound, required_samples
from svmpc.safety.superlevel_sampling import sample_superlevel_set
from svmpc.systems.dense_path import rk4_dense_path
from svmpc.systems.rate_disturbance import RateDisturbance

DEFAULT_LEVELS = (0.0, 0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.5)
CERTIFICATE_KEY = "certificate"
_LOG = logging.getLogger(__name__)
_WARNED: set[str] = set()  # unreadable certificates already logged (once each per process)
PATH_CHECK = "; l checked along the continuous path (RK4 dense output), not only at the control samples"
DEFAULT_BAND = 0.1  # width of the boundary band {delta <= V < delta + band} drawn beside the uniform states


@dataclass(frozen=True)
class LevelCertificate:
    """The certified level and how it was obtained."""

    level: float
    eps: float
    beta: float
    samples: int
    horizon_s: float
    time_step: float
    substeps: int
    seed: int
    levels_tried: list[dict[str, float]] = field(default_factory=list)
    certified_share_of_safe_set: float = float("nan")  # vol{V >= delta} / vol{V >= 0} in the box
    wall_time_s: float = 0.0
    method: str = ("scenario approach: HJ safe policy on the plant (zero-order hold, RK4) from N uniform "
                   "samples of {V >= level}, zero failures allowed")
    disturbance: dict[str, float] | None = None  # worst-case rate disturbance bounds the plant applied
    band: float | None = None  # N more states from {level <= V < level + band} at every level (None: none)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def summary(self) -> str:
        against = "" if not self.disturbance else f" against the worst-case disturbance {self.disturbance}"
        band = "" if not self.band else (f", nor 0 of {self.samples} of the band {{delta <= V < delta + "
                                         f"{self.band:g}}}")
        confidence = self.beta if not self.band else 2 * self.beta
        return (f"certified level delta = {self.level:g}: 0 of {self.samples} sampled states of {{V >= delta}}{band} "
                f"failed under the safe policy{against} within {self.horizon_s:g} s (eps = {self.eps:g} for each, at "
                f"confidence 1 - {confidence:g}); {{V >= delta}} is {100 * self.certified_share_of_safe_set:.1f}% "
                f"of {{V >= 0}}")


def certificate_of(vf: Any) -> LevelCertificate | None:
    """The certificate stored in a value's metadata, or None (logged once when one is stored but cannot be
    read, e.g. written by another version of svmpc: the value then counts as uncertified)."""
    data = getattr(vf, "metadata", {}).get(CERTIFICATE_KEY)
    if data is None:
        return None
    if isinstance(data, dict):
        try:
            return LevelCertificate(**data)
        except TypeError as exc:
            why = str(exc)
    else:
        why = f"a {type(data).__name__}, not a table"
    if why not in _WARNED:
        _WARNED.add(why)
        _LOG.warning("the value's stored certificate cannot be read (%s): it is ignored and the value counts as "
                     "uncertified; run `svmpc verify` again", why)
    return None


def certified_level(value_function: Any) -> float | None:
    """The level certified for a grid value (``svmpc verify``), or None."""
    if not isinstance(value_function, GridValueFunction):
        return None
    certificate = certificate_of(value_function)
    return None if certificate is None else certificate.level


def safe_policy_failures(vf: GridValueFunction, states: np.ndarray, failure_margin: Callable[[np.ndarray], np.ndarray],
                         steps: int, time_step: float, substeps: int,
                         disturbance: RateDisturbance | None = None, continuous: bool = True,
                         stop_at_first: bool = False) -> np.ndarray:
    """Which states enter the failure set when driven by the safe policy.

    ``continuous``: l is checked along the path between the samples (RK4's dense output), else
    after every control period only.  With a ``disturbance`` the plant applies its worst case
    against ``vf`` (held over each period).  ``stop_at_first``: stop after the control period in
    which the first state fails (the states that failed by then; the others are not followed).
    """
    x = np.array(states, dtype=float)
    failed = failure_margin(x) < 0.0
    for _ in range(steps):
        if stop_at_first and failed.any():
            break
        controls = vf.safe_controls(x)
        push = None
        if disturbance is not None:
            push = disturbance.worst_case(vf.values_and_gradients(x, extrapolate=True)[1])
        if continuous:
            path = rk4_dense_path(vf.system, x, controls, time_step, substeps, push)
            x = path.end
            failed |= np.min(failure_margin(path.samples), axis=0) < 0.0
        else:
            x = vf.system.rk4_step(x, controls, time_step, substeps, push)
            failed |= failure_margin(x) < 0.0
    return failed


def certificate_samples(eps: float, beta: float, band: float | None = DEFAULT_BAND) -> int:
    """N states a draw for (eps, beta), refused in one line beyond ``MAX_CHECK_SAMPLES`` or when the two
    draws' confidence 1 - 2 beta would not be positive."""
    n = required_samples(eps, beta)
    if n > MAX_CHECK_SAMPLES:
        count = f"{n:,}" if n < 10**12 else f"{float(n):.3g}"
        raise ConfigError(f"eps = {eps:g}, beta = {beta:g} need N = {count} states a draw, more than "
                          f"{MAX_CHECK_SAMPLES:,}: raise --eps or --beta")
    if band is not None and not 2.0 * beta < 1.0:
        raise ConfigError(f"with the band draw the confidence is 1 - 2 beta: need beta < 0.5, got {beta:g}")
    return n


def certify_level(
    vf: GridValueFunction,
    failure_margin: Callable[[np.ndarray], np.ndarray],
    sampling_box: tuple[np.ndarray, np.ndarray],
    horizon_s: float,
    time_step: float,
    substeps: int = 4,
    eps: float = 0.01,
    beta: float = 1e-6,
    seed: int = 0,
    levels: Sequence[float] = DEFAULT_LEVELS,
    log: Callable[[str], None] = print,
    disturbance: RateDisturbance | None = None,
    state_names: tuple[str, ...] | None = None,
    band: float | None = DEFAULT_BAND,
    quick: bool = False,
) -> LevelCertificate:
    """The smallest of ``levels`` (tried in increasing order) at which no sampled state fails.

    With a ``disturbance`` the plant applies its worst case (see :func:`safe_policy_failures`).
    With a ``band`` (> 0) every level also draws N states from {level <= V < level + band}.
    ``quick``: a level's check runs its band draw first and ends at the first failure (the other
    draw is then not run), so a failed level records one draw's count up to that point
    (``"stopped": True``); the same states are drawn and the same level is certified as without it.

    Raises ConvergenceError when every level fails.
    """
    check_eps_beta(eps, beta)
    if band is not None and not (np.isfinite(band) and band > 0.0):
        raise ConfigError(f"--band must be a positive number, got {band}")
    n = certificate_samples(eps, beta, band)
    steps = int(round(horizon_s / time_step))
    lower, upper = (np.asarray(b, dtype=float) for b in sampling_box)
    tried: list[dict[str, float]] = []
    start = time.perf_counter()

    def failures_among(states: np.ndarray) -> int:
        return int(np.count_nonzero(safe_policy_failures(vf, states, failure_margin, steps, time_step,
                                                         substeps, disturbance, stop_at_first=quick)))

    for level in sorted(float(v) for v in levels):
        index = len(tried)
        uniform = sample_superlevel_set(vf, n, level, np.random.default_rng([seed, index]), lower, upper)
        in_band = None if band is None else sample_superlevel_set(
            vf, n, level, np.random.default_rng([seed, index, 1]), lower, upper, below=level + band)
        if quick:  # the band first (where failures show), each draw only until its first failure
            draws = [("band_failures", in_band)] if in_band is not None else []
            entry = {"level": level}
            for key, states in [*draws, ("failures", uniform)]:
                entry[key] = failures_among(states)
                if entry[key]:
                    where = f"the band {{{level:g} <= V < {level + band:g}}}" if key == "band_failures" else \
                        f"{{V >= {level:g}}}"
                    entry["stopped"] = True
                    tried.append(entry)
                    log(f"level {level:g}: a state of {where} failed under the safe policy (the quick check stops "
                        f"at the first failure; `svmpc verify` counts them all)")
                    break
            if entry.get("stopped"):
                continue
        failures = entry["failures"] if quick else failures_among(uniform)
        bound = float(epsilon_bound(n, failures, beta))
        entry = {"level": level, "failures": failures, "eps_bound": bound}
        line = (f"level {level:g}: {failures} of {n} states failed under the safe policy within {horizon_s:g} s "
                f"(eps bound {bound:.4f} at confidence 1 - {beta:g})")
        if in_band is not None:
            entry["band_failures"] = band_failures = 0 if quick else failures_among(in_band)
            entry["band_eps_bound"] = float(epsilon_bound(n, band_failures, beta))
            line += f"; {band_failures} of {n} in the band {{{level:g} <= V < {level + band:g}}}"
            failures += band_failures
        tried.append(entry)
        log(line)
        if failures == 0:
            share = _superlevel_share(vf, level, lower, upper, seed)
            described = None
            if disturbance is not None:
                names = state_names or tuple(f"x{i}" for i in range(disturbance.state_dim))
                described = disturbance.describe(names)
            method = LevelCertificate.method + PATH_CHECK
            if band is not None:
                method += f"; also N uniform samples of the band {{level <= V < level + {band:g}}}"
            if quick:
                method += "; quick: the band drawn first, a failed level's check stopped at its first failure"
            return LevelCertificate(level, eps, beta, n, horizon_s, time_step, substeps, seed, tried, share,
                                    time.perf_counter() - start, disturbance=described, band=band, method=method)
    raise ConvergenceError(f"no level certified: every level tried ({', '.join(f'{v:g}' for v in levels)}) had "
                           f"failures under the safe policy; refine the grid or try higher levels")


def _superlevel_share(vf: GridValueFunction, level: float, lower: np.ndarray, upper: np.ndarray,
                      seed: int, samples: int = 200_000) -> float:
    """Monte-Carlo vol{V >= level} / vol{V >= 0} in the box."""
    x = np.random.default_rng([seed, 99]).uniform(lower, upper, size=(samples, lower.size))
    v = vf.values_at(x, extrapolate=True)
    safe = np.count_nonzero(v >= 0.0)
    return float(np.count_nonzero(v >= level) / safe) if safe else 0.0
