"""Self-collision of an arm: distances between collision spheres on links that can touch each other.

For a pair (i, j) of spheres (centres c_i(q), c_j(q), radii r_i, r_j) the pair
distance is d_ij = |c_i - c_j| - r_i - r_j: the exact distance between the two
spheres when apart, negative when they overlap.  Its Jacobian is
u^T (J_i - J_j) with u = (c_i - c_j) / |c_i - c_j| and J_s the translation
Jacobian of centre s (within AXIS_EPS of coincident centres u is the x axis,
as the obstacle kernels' degenerate gradients).  Every pair is evaluated from
one pinocchio pass in one vectorised numpy expression.

Which pairs (:class:`SelfPairRule`, :func:`select_sphere_pairs`):

* never two spheres with the same parent joint (no joint between their links: their distance is
  fixed by the model, not by the motion);
* with an SRDF, the link pairs it disables (``<disable_collisions>``, svmpc.systems.srdf_files) are
  skipped and every other pair is kept;
* without one, the fallback skips *adjacent* links (their parent joints are parent and child in the
  controlled model's joint tree: one moving joint between them, so they touch at that joint) and keeps
  every other pair;
* then, in both cases, a seeded sample of configurations uniform in the joint ranges is drawn: a sphere
  pair that overlaps at **every** sample cannot be enforced (every state would be infeasible) and is
  dropped, and reported; a pair that **never** overlaps over the samples is **kept**.  MoveIt also
  disables never-in-contact pairs, but a finite sample does not show that a pair cannot touch, and a
  kept pair costs one distance per evaluation, not a QP row (the rows take the nearest pairs only).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from svmpc.errors import ConfigError
from svmpc.geometry.arm_spheres import _SKEW9, SphereModel
from svmpc.geometry.solid_shapes import AXIS_EPS
from svmpc.systems.srdf_files import LinkPair, link_pair

SKIP_SAME_BODY = "same body"  # no joint between the links
SKIP_SRDF = "srdf"  # the robot's SRDF disables the link pair
SKIP_ADJACENT = "adjacent"  # no SRDF: one moving joint between the links
SKIP_ALWAYS = "always overlapping"  # the sphere pair overlaps at every sampled configuration
DEFAULT_SAMPLES = 1000
DEFAULT_SEED = 0


@dataclass(frozen=True)
class SelfPairRule:
    """Which link pairs the self-collision check skips: the SRDF's disabled pairs (``srdf_disabled``), or
    adjacency where there is no SRDF (None); then sphere pairs overlapping at all of ``samples`` seeded
    configurations (see the module docstring)."""

    srdf_disabled: tuple[LinkPair, ...] | None = None
    samples: int = DEFAULT_SAMPLES
    seed: int = DEFAULT_SEED

    def __post_init__(self) -> None:
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) or self.samples < 1:
            raise ConfigError(f"self-collision samples must be an integer >= 1, got {self.samples!r}")
        if self.srdf_disabled is not None:
            object.__setattr__(self, "srdf_disabled", tuple(sorted({link_pair(a, b) for a, b in self.srdf_disabled})))

    @property
    def source(self) -> str:
        """``"srdf"`` or ``"adjacency"``: where the disabled link pairs come from."""
        return "srdf" if self.srdf_disabled is not None else "adjacency"

    def link_reason(self, model: pin.Model, link_a: str, joint_a: int, link_b: str, joint_b: int) -> str | None:
        """Why the pair of links (on parent joints ``joint_a``, ``joint_b`` of ``model``) is skipped; None:
        it is checked."""
        if joint_a == joint_b:
            return SKIP_SAME_BODY
        if self.srdf_disabled is not None:
            return SKIP_SRDF if link_pair(link_a, link_b) in set(self.srdf_disabled) else None
        if model.parents[joint_a] == joint_b or model.parents[joint_b] == joint_a:
            return SKIP_ADJACENT
        return None

    def describe(self) -> dict:
        return {"source": self.source, "samples": self.samples, "seed": self.seed,
                "disabled": None if self.srdf_disabled is None else [list(p) for p in self.srdf_disabled]}


@dataclass(frozen=True)
class SelfPairSelection:
    """The checked sphere pairs (p, 2) and what was skipped, by reason (sphere pairs)."""

    pairs: np.ndarray
    skipped: dict[str, int]
    always_overlapping: tuple[LinkPair, ...]  # the link pairs of the dropped sphere pairs
    never_overlapping: int  # checked pairs that did not overlap at any sample (kept)
    rule: SelfPairRule

    def describe(self) -> dict:
        return {"pairs": int(len(self.pairs)), "skipped": dict(self.skipped),
                "always_overlapping": [list(p) for p in self.always_overlapping],
                "never_overlapping_kept": self.never_overlapping, "rule": self.rule.describe()}


def candidate_pairs(spheres: SphereModel, rule: SelfPairRule) -> tuple[np.ndarray, dict[str, int]]:
    """Sphere pairs (i < j) whose links the rule checks, and the count skipped per reason."""
    links = [s.link for s in spheres.spheres]
    joints = spheres.parent_joints()
    kept: list[tuple[int, int]] = []
    skipped: dict[str, int] = {}
    for i in range(len(links)):
        for j in range(i + 1, len(links)):
            reason = rule.link_reason(spheres.model, links[i], joints[i], links[j], joints[j])
            if reason is None:
                kept.append((i, j))
            else:
                skipped[reason] = skipped.get(reason, 0) + 1
    return np.array(kept, dtype=int).reshape(-1, 2), skipped


def select_sphere_pairs(spheres: SphereModel, rule: SelfPairRule, lower: np.ndarray,
                        upper: np.ndarray) -> SelfPairSelection:
    """The rule's sphere pairs, less those overlapping at every one of its seeded samples in [lower, upper]."""
    pairs, skipped = candidate_pairs(spheres, rule)
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    if lower.shape != (spheres.model.nq,) or upper.shape != lower.shape or not np.all(np.isfinite(upper - lower)):
        raise ConfigError(f"self-collision samples need finite joint ranges for {spheres.model.nq} joints")
    if len(pairs) == 0:
        return SelfPairSelection(pairs, skipped, (), 0, rule)
    rng = np.random.default_rng(rule.seed)
    samples = rng.uniform(lower, upper, size=(rule.samples, spheres.model.nq))
    distances = SelfCollision(spheres, pairs).pair_distances_along(samples)  # (samples, p)
    always = np.all(distances < 0.0, axis=0)
    never = int(np.count_nonzero(np.all(distances >= 0.0, axis=0)))
    links = [s.link for s in spheres.spheres]
    dropped = tuple(sorted({link_pair(links[i], links[j]) for i, j in pairs[always]}))
    if always.any():
        skipped[SKIP_ALWAYS] = int(np.count_nonzero(always))
    return SelfPairSelection(pairs[~always], skipped, dropped, never, rule)


class SelfCollision:
    """Distances between pairs of an arm's collision spheres (p pairs of a :class:`SphereModel`)."""

    def __init__(self, spheres: SphereModel, pairs: np.ndarray, selection: SelfPairSelection | None = None) -> None:
        pairs = np.asarray(pairs, dtype=int).reshape(-1, 2)
        if len(pairs) == 0:
            raise ConfigError("self-collision: no sphere pair to check (every link pair is skipped)")
        if pairs.min() < 0 or pairs.max() >= spheres.size or np.any(pairs[:, 0] == pairs[:, 1]):
            raise ConfigError(f"self-collision: pairs must name two distinct spheres of {spheres.size}")
        self.spheres = spheres
        self.pairs = pairs
        self.selection = selection
        self._i, self._j = pairs[:, 0].copy(), pairs[:, 1].copy()
        radii = spheres.radii()
        self._radius_sum = radii[self._i] + radii[self._j]
        self._mask3 = spheres.mask[:, None, :]  # (m, 1, nv)

    @property
    def pair_count(self) -> int:
        """Number of checked sphere pairs p."""
        return len(self.pairs)

    def pair_links(self) -> list[LinkPair]:
        """The links of each pair's spheres (in pair order, not sorted)."""
        links = [s.link for s in self.spheres.spheres]
        return [(links[i], links[j]) for i, j in self.pairs]

    def pair_distances(self, q: np.ndarray) -> np.ndarray:
        """(p,) distances |c_i - c_j| - r_i - r_j (m) at q."""
        c = self.spheres.centers(q)
        return np.linalg.norm(c[self._i] - c[self._j], axis=1) - self._radius_sum

    def pair_distances_along(self, configurations: np.ndarray) -> np.ndarray:
        """(T, p) pair distances at T configurations (T, nq)."""
        count = len(np.asarray(configurations))
        centers = self.spheres.centers_along(configurations).reshape(3, count, self.spheres.size)
        difference = centers[:, :, self._i] - centers[:, :, self._j]  # (3, T, p)
        return np.sqrt(np.einsum("ktp,ktp->tp", difference, difference)) - self._radius_sum

    def pair_distances_and_jacobians(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pair distances (p,) and their Jacobians d/dq (p, nv)."""
        centers, spatial = self.spheres.centers_and_spatial_jacobian(q)  # (3, m), (6, nv)
        m, nv = centers.shape[1], spatial.shape[1]
        velocity = spatial[:3] - ((centers.T @ _SKEW9).reshape(3 * m, 3) @ spatial[3:]).reshape(m, 3, nv)
        velocity *= self._mask3  # (m, 3, nv): d centre / d q
        difference = (centers[:, self._i] - centers[:, self._j]).T  # (p, 3)
        norm = np.sqrt(np.einsum("pk,pk->p", difference, difference))
        degenerate = norm <= AXIS_EPS
        unit = difference / np.where(degenerate, 1.0, norm)[:, None]
        if degenerate.any():
            unit[degenerate] = (1.0, 0.0, 0.0)
        rows = np.einsum("pk,pkn->pn", unit, velocity[self._i] - velocity[self._j])
        return norm - self._radius_sum, rows

    def reach_radii(self) -> np.ndarray:
        """(p, nv): rho_i + rho_j, so |d(c_i - c_j)/dt| <= sum_k (rho_i + rho_j)_k |v_k| (SphereModel.reach_radii)."""
        rho = self.spheres.reach_radii()
        return rho[self._i] + rho[self._j]

    def closest_pair(self, q: np.ndarray) -> tuple[str, str, float]:
        """(link of sphere i, link of sphere j, distance) of the closest pair at q."""
        distances = self.pair_distances(q)
        k = int(np.argmin(distances))
        a, b = self.pair_links()[k]
        return a, b, float(distances[k])

    def min_distance(self, q: np.ndarray) -> float:
        """The smallest pair distance at q (m; negative: two spheres overlap)."""
        return float(self.pair_distances(q).min())

    def arrays(self) -> dict[str, object]:
        """The spheres' and pairs' numbers for the compiled rows (svmpc.control.native_arm_rows)."""
        spheres = self.spheres
        return {"joints": spheres.parent_joints(), "offsets": spheres.joint_offsets(), "radii": spheres.radii(),
                "mask": np.asarray(spheres.mask, dtype=float), "pairs": self.pairs.astype(float)}

    def describe(self) -> dict:
        out = {"spheres": self.spheres.size, "pairs": self.pair_count}
        if self.selection is not None:
            out["selection"] = self.selection.describe()
        return out

