"""When two grasps are the same grasp, and how many distinct grasps a grasp set holds.

**The same grasp.** Two four-contact grasps A and B are the same when their contacts can
be matched one to one, in any order, with every matched pair within the position
tolerance (Euclidean distance of the contact points) and the angle tolerance (angle
between the outward normals): some permutation pi of {0, 1, 2, 3} has
``|p_A[i] - p_B[pi(i)]| <= position_m`` and ``angle(n_A[i], n_B[pi(i)]) <= angle_deg`` for
every i (:func:`same_grasp`). The tolerances (:meth:`Tolerance.for_object`, the reasons in
docs/planners.md, "Distinct grasps"):

- position ``max(POSITION_TOL_M, POSITION_TOL_RHO * rho)`` = max(5 mm, 0.05 rho): 5 mm is
  the default fingertip's radius (harness.sim.hand, ``fingertip_radius_m``), five times
  the modelled execution noise (1 mm): two contact centres closer than a tip's radius
  are one placement of that tip. The relative part takes over above rho = 10 cm (objects
  larger than about 17 cm across): the metrics are scale-free (torques / rho), so on a
  40 cm object a 5 mm move is what a 1.25 mm move is on a 10 cm one; 0.05 rho is the
  convention of the settle tolerance (docs/protocol.md).
- angle ``ANGLE_TOL_DEG`` = 15 deg, the geometry check's tolerance for "the same surface
  direction" (docs/protocol.md): contacts across an edge are different contacts.

**Distinct grasps of a set.** "The same" is not transitive (A ~ B and B ~ C without
A ~ C), so a set's count needs a rule; chaining (connected components) would merge a
whole densely sampled face into one grasp. The rule is the greedy one: take the grasps in
an order, and a grasp is *distinct* (a leader) when it is not the same as any earlier
leader; every grasp is then the same as some leader, and no two leaders are the same.

- :func:`count_distinct` / :func:`distinct_leaders` with the *canonical* order (grasps
  sorted by their contacts' coordinates): the count is a function of the set alone, not
  of the order of the grasps or of the contacts within a grasp. It is exact for the
  definition: every pair of grasps that are the same is found (a spatial hash of the
  contacts, below), none is guessed.
- :class:`DistinctTracker` and ``order="given"``: the grasps in the order they were
  found, incrementally (a grasp's status never changes when later grasps arrive, so the
  count after n grasps never decreases): what "the K-th distinct grasp was found at
  iteration i" and the planners' stop-when-enough budget (PlanConfig.enough_grasps)
  use. The two orders give the same count whenever every group of mutually-same grasps
  is farther than the tolerance from every other (the relation is then transitive); in
  general they may differ by the non-transitive cases, and each is exact for its order.

The hash: the grasps' contacts are first deduplicated (a planner's grasps share their
surface samples: a few hundred distinct contacts for hundreds of thousands of grasps);
the pairs of distinct contacts within the tolerances come from a k-d tree; then every
grasp B that is the same as A has, for each contact of A, one contact among that
contact's compatible ones, so the candidates are the products of the four compatibility
lists, looked up among the grasps' sorted contact keys. With a position tolerance below
the sample spacing most lists hold the contact alone, and the search costs about one
lookup per grasp.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import permutations

import numpy as np

from harness.core.errors import PlannerError

POSITION_TOL_M = 0.005     # the default fingertip radius (HandConfig.fingertip_radius_m)
POSITION_TOL_RHO = 0.05    # ... or this fraction of rho, whichever is larger
ANGLE_TOL_DEG = 15.0       # the geometry check's normal tolerance (docs/protocol.md)
# Surface coverage of a task's kept grasps: the fraction of its surface samples within
# COVERAGE_RADIUS_RHO * rho of some kept contact (docs/formats.md, timings.csv coverage).
COVERAGE_RADIUS_RHO = 0.2

_PERMUTATIONS = np.array(list(permutations(range(4))), dtype=np.int64)  # (24, 4)
_MAX_CONTACTS = 55000      # V^4 must fit in int64 (the grasp keys)
_EXPAND_CHUNK = 1 << 22    # candidate rows per chunk of the hash search


@dataclass(frozen=True)
class Tolerance:
    """When two contacts are the same contact: points within ``position_m`` (metres) and
    normals within ``angle_deg`` (degrees)."""

    position_m: float
    angle_deg: float = ANGLE_TOL_DEG

    def __post_init__(self) -> None:
        if not (self.position_m >= 0 and math.isfinite(self.position_m)):
            raise PlannerError(f"position tolerance {self.position_m!r} m must be >= 0")
        if not (0 <= self.angle_deg <= 180):
            raise PlannerError(f"angle tolerance {self.angle_deg!r} deg must be in [0, 180]")

    @classmethod
    def for_object(cls, rho: float) -> Tolerance:
        """The harness's tolerance for an object of radius ``rho`` (ObjectModel.rho, m):
        max(5 mm, 0.05 rho) and 15 deg (the module docstring gives the reasons)."""
        return cls(max(POSITION_TOL_M, POSITION_TOL_RHO * float(rho)), ANGLE_TOL_DEG)

    @property
    def cos_angle(self) -> float:
        return math.cos(math.radians(self.angle_deg))


def _compatible(pa, na, pb, nb, tol: Tolerance) -> np.ndarray:
    """(..., 4, 4) bool: contact i of A and contact j of B are the same contact."""
    d2 = np.sum((pa[..., :, None, :] - pb[..., None, :, :]) ** 2, axis=-1)
    cos = np.sum(na[..., :, None, :] * nb[..., None, :, :], axis=-1)
    return (d2 <= tol.position_m ** 2) & (cos >= tol.cos_angle)


def same_grasp(points_a, normals_a, points_b, normals_b, tol: Tolerance) -> np.ndarray:
    """Whether grasps A and B are the same grasp (the module docstring's definition):
    arrays (..., 4, 3) that broadcast against each other; returns a bool array (...)."""
    c = _compatible(np.asarray(points_a, float), np.asarray(normals_a, float),
                    np.asarray(points_b, float), np.asarray(normals_b, float), tol)
    # c[..., i, pi(i)] for the 24 permutations pi: (..., 24, 4)
    rows = np.arange(4)
    return np.any(np.all(c[..., rows, _PERMUTATIONS], axis=-1), axis=-1)


def _vocabulary(points: np.ndarray, normals: np.ndarray):
    """Distinct contacts (V, 6) in lexicographic order and each grasp's four contact ids
    sorted ascending (G, 4): the canonical, order-free description of the set."""
    rows = np.concatenate([points, normals], axis=2).reshape(-1, 6)
    vocab, inv = np.unique(rows, axis=0, return_inverse=True)
    if len(vocab) > _MAX_CONTACTS:
        raise PlannerError(f"{len(vocab)} distinct contacts are too many for the distinct-"
                           f"grasp count; at most {_MAX_CONTACTS}")
    return vocab, np.sort(inv.reshape(-1, 4), axis=1)


def _keys(ids: np.ndarray, v: int) -> np.ndarray:
    v = np.int64(max(v, 1))
    i = ids.astype(np.int64)
    return ((i[:, 0] * v + i[:, 1]) * v + i[:, 2]) * v + i[:, 3]


def _neighbours(vocab: np.ndarray, tol: Tolerance) -> tuple[np.ndarray, np.ndarray]:
    """CSR lists (ptr, idx) of the contacts compatible with each contact (itself too)."""
    from scipy.spatial import cKDTree
    v = len(vocab)
    pts, nrm = vocab[:, :3], vocab[:, 3:]
    # a hair wider than the tolerance, then the exact test of same_grasp (the k-d tree's
    # distances round differently from the squared sums)
    pairs = cKDTree(pts).query_pairs(tol.position_m * (1 + 1e-9) + 1e-15,
                                     output_type="ndarray")
    if len(pairs):
        a, b = pairs[:, 0], pairs[:, 1]
        ok = (np.sum((pts[a] - pts[b]) ** 2, axis=1) <= tol.position_m ** 2) & \
            (np.sum(nrm[a] * nrm[b], axis=1) >= tol.cos_angle)
        a, b = a[ok], b[ok]
    else:
        a = b = np.zeros(0, np.int64)
    src = np.concatenate([np.arange(v), a, b])
    dst = np.concatenate([np.arange(v), b, a])
    order = np.lexsort((dst, src))
    src, dst = src[order], dst[order]
    ptr = np.zeros(v + 1, np.int64)
    np.add.at(ptr, src + 1, 1)
    return np.cumsum(ptr), dst.astype(np.int64)


def _same_pairs(ids: np.ndarray, keys: np.ndarray, ptr: np.ndarray, nbr: np.ndarray,
                v: int) -> tuple[np.ndarray, np.ndarray]:
    """Every pair (u, w), u != w, of distinct grasps (rows of ``ids``, sorted ``keys``)
    that are the same grasp: w's contacts are one compatible contact per contact of u."""
    deg = ptr[1:] - ptr[:-1]
    work = np.prod(deg[ids].astype(np.float64), axis=1)  # candidate rows per grasp
    out_u, out_w = [], []
    start = 0
    while start < len(ids):
        # grasps per chunk so that the expansion stays within _EXPAND_CHUNK rows
        cum = np.cumsum(work[start:])
        stop = start + max(1, int(np.searchsorted(cum, _EXPAND_CHUNK, side="right")))
        rows = np.arange(start, stop)
        chosen = np.zeros((len(rows), 0), np.int64)
        for k in range(4):
            c = ids[rows, k]
            d = deg[c]
            rep = np.repeat(np.arange(len(rows)), d)
            offs = np.arange(len(rep)) - np.repeat(np.cumsum(d) - d, d)
            chosen = np.concatenate([chosen[rep], nbr[ptr[c[rep]] + offs][:, None]], axis=1)
            rows = rows[rep]
        cand = _keys(np.sort(chosen, axis=1), v)
        at = np.searchsorted(keys, cand)
        at_ok = np.minimum(at, len(keys) - 1)
        hit = (keys[at_ok] == cand) & (at_ok != rows)
        out_u.append(rows[hit])
        out_w.append(at_ok[hit])
        start = stop
    u = np.concatenate(out_u) if out_u else np.zeros(0, np.int64)
    w = np.concatenate(out_w) if out_w else np.zeros(0, np.int64)
    return u, w


def _greedy(rank: np.ndarray, u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Leaders of the greedy rule: vertices in ``rank`` order, a vertex a leader when no
    earlier neighbour is one (edges (u, w), both directions present)."""
    n = len(rank)
    leader = np.ones(n, bool)
    earlier = rank[w] < rank[u]
    u, w = u[earlier], w[earlier]
    if not len(u):
        return leader
    order = np.lexsort((rank[w], rank[u]))
    u, w = u[order], w[order]
    starts = np.flatnonzero(np.r_[True, u[1:] != u[:-1]])
    ends = np.r_[starts[1:], len(u)]
    heads = u[starts]
    by_rank = np.argsort(rank[heads], kind="stable")
    wl = w.tolist()
    flags = bytearray(b"\x01") * n  # a vertex without an earlier neighbour leads
    for j in by_rank.tolist():
        s, e = int(starts[j]), int(ends[j])
        if any(flags[x] for x in wl[s:e]):
            flags[int(heads[j])] = 0
    return np.frombuffer(bytes(flags), dtype=np.uint8).astype(bool)


def distinct_leaders(points, normals, tol: Tolerance, order: str = "canonical"
                     ) -> np.ndarray:
    """(G,) bool: the distinct grasps (leaders) of a set of G grasps (arrays (G, 4, 3)).

    ``order = "canonical"``: the greedy rule over the grasps sorted by their contacts
    (the result's count depends on the set only; among exact repeats of a leader the
    first row is marked). ``order = "given"``: the grasps in their row order (the order
    they were found); the first n rows' leaders are the leaders of the first n grasps.
    """
    pts = np.asarray(points, float).reshape(-1, 4, 3)
    nrm = np.asarray(normals, float).reshape(len(pts), 4, 3)
    g = len(pts)
    if g == 0:
        return np.zeros(0, bool)
    if order not in ("canonical", "given"):
        raise PlannerError(f"order = {order!r}: 'canonical' or 'given'")
    vocab, ids = _vocabulary(pts, nrm)
    keys_all = _keys(ids, len(vocab))
    keys, first = np.unique(keys_all, return_index=True)
    uids = ids[first]
    ptr, nbr = _neighbours(vocab, tol)
    u, w = _same_pairs(uids, keys, ptr, nbr, len(vocab))
    rank = np.arange(len(keys)) if order == "canonical" else first.astype(np.int64)
    lead = _greedy(rank, u, w)
    out = np.zeros(g, bool)
    out[first[lead]] = True  # first occurrence of each leading contact set
    return out


def count_distinct(points, normals, tol: Tolerance) -> int:
    """Distinct grasps of a set (the canonical greedy rule; see the module docstring)."""
    return int(distinct_leaders(points, normals, tol).sum())


class DistinctTracker:
    """The distinct grasps of a sequence, grasp by grasp (``order = "given"``).

    ``offer(points, normals, limit)`` takes the next grasps (B, 4, 3) in the order they
    were found and returns (B,) bool, the new leaders; with ``limit`` it stops at the
    grasp that makes ``limit`` leaders and marks none after it (``stop_at``: that grasp's
    row in the batch, else None), so a budget can stop on exactly that grasp.
    """

    _SUB = 256  # grasps compared at once (B x B within, B x leaders across)

    def __init__(self, tol: Tolerance) -> None:
        self.tol = tol
        self._pts = np.zeros((0, 4, 3))
        self._nrm = np.zeros((0, 4, 3))
        self.stop_at: int | None = None

    @property
    def count(self) -> int:
        return len(self._pts)

    def offer(self, points, normals, limit: int | None = None) -> np.ndarray:
        pts = np.asarray(points, float).reshape(-1, 4, 3)
        nrm = np.asarray(normals, float).reshape(len(pts), 4, 3)
        out = np.zeros(len(pts), bool)
        self.stop_at = None
        for s in range(0, len(pts), self._SUB):
            if limit is not None and self.count >= limit:
                break
            p, n = pts[s:s + self._SUB], nrm[s:s + self._SUB]
            covered = np.zeros(len(p), bool)
            if self.count:
                covered = same_grasp(p[:, None], n[:, None], self._pts[None],
                                     self._nrm[None], self.tol).any(axis=1)
            rest = np.flatnonzero(~covered)
            if len(rest):
                within = same_grasp(p[rest][:, None], n[rest][:, None], p[rest][None],
                                    n[rest][None], self.tol)
                taken = np.zeros(len(rest), bool)
                new: list[int] = []
                for j in range(len(rest)):
                    if taken[j]:
                        continue
                    new.append(j)
                    taken |= within[j]
                    if limit is not None and self.count + len(new) >= limit:
                        break
                rows = rest[new]
                out[s + rows] = True
                self._pts = np.concatenate([self._pts, p[rows]])
                self._nrm = np.concatenate([self._nrm, n[rows]])
                if limit is not None and self.count >= limit:
                    self.stop_at = int(s + rows[-1])
                    break
        return out


def surface_coverage(sample_points, contact_points, radius_m: float) -> float:
    """Fraction of the surface samples (N, 3) within ``radius_m`` of some contact (any
    shape (..., 3)); NaN without samples, 0 without contacts. With the even (farthest-
    point) sampler the samples are nearly equal-area, so this is the covered fraction of
    the surface."""
    s = np.asarray(sample_points, float).reshape(-1, 3)
    c = np.asarray(contact_points, float).reshape(-1, 3)
    if not len(s):
        return math.nan
    if not len(c):
        return 0.0
    from scipy.spatial import cKDTree
    d, _ = cKDTree(c).query(s, k=1, distance_upper_bound=radius_m * (1 + 1e-12))
    return float(np.mean(d <= radius_m * (1 + 1e-12)))
