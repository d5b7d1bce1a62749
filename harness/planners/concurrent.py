"""Concurrent-grasp planner (Watcharawisetkul and Niparnan's "Quickgrasp", from "A Fast
Approach in Generating High Quality Grasps"; a precursor in Roa and Suárez, "Grasp
synthesis for 3D objects", 2006, §3.2.2).

A four-finger grasp is concurrent if (C1) lines inside the four double-sided friction
cones meet in one point p and (C2) the vectors along those lines, pointing into the
object, positively span R^3. Forces through one point exert no torque about it, so with
the lines strictly inside the open cones the grasp is a non-marginal equilibrium, hence
force closure. Per iteration (Watcharawisetkul's loop):

    p <- sample a concurrent point (strategy)
    M <- {s in S : p inside s's double-sided friction cone}
    V <- {inward unit(p - m) : m in M}
    G <- every 4-subset of V that positively spans R^3

Strategies for p: ``uniform`` in the axis-aligned bounding box (baseline); ``near_cm``
normal around the centre of mass with sigma = AABB extent / 9 per axis (one public
implementation's choice); ``medial_point`` the shrinking-ball medial centre of a random
surface sample (harness/geometry/medial.py), drawn from the centres whose cone
members can positively span R^3 (medial_pool).

Linearisation: the metrics use an m-edge polygon *inscribed* in the circular cone, whose
inscribed circle has radius mu cos(pi/m). Membership therefore uses the effective
coefficient ``mu cos(pi/m) (1 - angle_margin)``, so every line lies strictly inside the
polygonal cone and every returned grasp passes ``harness.analytic.metrics.force_closure``.
"""

from __future__ import annotations

import time
from functools import lru_cache
from itertools import combinations
from math import comb

import numpy as np

from harness.core.errors import PlannerError
from harness.planners.planner import (
    STOP_ITERATIONS,
    STOP_TIME,
    GraspAccumulator,
    Planner,
    quad_keys,
    random_quadruples,
    register_planner,
)
from harness.planners.strategies import CONCURRENT_STRATEGIES

NEAR_CM_SIGMA_FRACTION = 1.0 / 9.0  # sigma = AABB extent / 9 per axis
SMALL_SET = 32  # up to this |V| all 4-subsets are tested in one array (C(32,4) = 35960)
CHUNK_ELEMENTS = 1 << 17  # bound on (triples x |V|) per chunk in the large-set path
MIN_DISTANCE_REL = 1e-9  # p closer than this * rho to a sample: no line direction
SAMPLE_CHUNK = 1 << 16  # 4-subsets drawn per chunk when a point is sampled
# grasps_per_point: the first chunk of draws (doubling up to SAMPLE_CHUNK), and the share of
# an enumerable point's C(k, 4) that may be drawn before enumerating it instead. A draw
# (random_quadruples + positively_spanning) costs about 4 enumerated subsets
# (docs/planners.md), so 1/16 of the subsets drawn is ~1/4 of one enumeration, the most
# the early stop can add to a point that has fewer than ~16 K.
K_FIRST_CHUNK = 1 << 10
K_DRAW_FRACTION = 16


@lru_cache(maxsize=SMALL_SET + 1)
def _all_quads(k: int) -> np.ndarray:
    """(C(k,4), 4) lexicographic 4-subsets of range(k)."""
    if k < 4:
        return np.zeros((0, 4), np.int64)
    out = np.fromiter((x for c in combinations(range(k), 4) for x in c), np.int64)
    out = out.reshape(-1, 4)
    out.setflags(write=False)
    return out


def cone_membership(p: np.ndarray, points: np.ndarray, normals_out: np.ndarray,
                    mu_eff: float, min_distance: float) -> tuple[np.ndarray, np.ndarray]:
    """Samples whose double-sided friction cone contains p, and the inward line directions.

    A sample s (outward normal n) qualifies when the line s-p makes an angle below
    atan(mu_eff) with the normal line, on either side of the surface. Returns (idx (k,),
    V (k, 3)) with V the unit direction along s-p that points into the object (V.n < 0).
    """
    d = p[None, :] - points
    dist = np.linalg.norm(d, axis=1)
    far = dist > min_distance
    cos = -np.einsum("ij,ij->i", d, normals_out) / np.where(far, dist, 1.0)  # vs inward n
    inside = far & (np.abs(cos) > 1.0 / np.sqrt(1.0 + mu_eff * mu_eff))
    idx = np.flatnonzero(inside)
    v = d[idx] / dist[idx, None] * np.sign(cos[idx])[:, None]
    return idx, v


def spans_r3(v: np.ndarray) -> bool:
    """Whether the directions v (k, 3) positively span R^3, i.e. the origin lies strictly
    inside their convex hull: necessary for any 4-subset of them to (a subset's cone is in
    theirs), not sufficient (the six +-axes span, no 4 of them do). One qhull call."""
    from scipy.spatial import ConvexHull, QhullError
    try:
        hull = ConvexHull(v)
    except QhullError:  # flat (coplanar directions) or degenerate: no 3-D span
        return False
    # qhull's facets: n.x + offset <= 0 inside; at the origin the value is the offset.
    return bool(np.all(hull.equations[:, 3] < -1e-12))


def positively_spanning(v1, v2, v3, v4, lam_min: float) -> np.ndarray:
    """Boolean: the four unit vectors positively span R^3 with margin (broadcasting).

    The null vector of [v1 v2 v3 v4] is lambda = (det(v2,v3,v4), -det(v1,v3,v4),
    det(v1,v2,v4), -det(v1,v2,v3)); the vectors positively span R^3 iff all lambda have
    one sign (the origin is strictly inside their tetrahedron): the a, b, c sign test of
    docs/algorithms.md. ``lam_min`` asks every normalised weight lambda_i / sum|lambda| to exceed
    it, which keeps the equilibrium away from degenerate (marginal) configurations.
    """
    a = np.cross(v2, v3)
    b = np.cross(v1, v3)
    c = np.cross(v1, v2)
    l1 = np.einsum("...j,...j->...", a, v4)
    l2 = -np.einsum("...j,...j->...", b, v4)
    l3 = np.einsum("...j,...j->...", c, v4)
    l4 = -np.einsum("...j,...j->...", a, v1)
    return _same_sign(l1, l2, l3, l4, lam_min)


def _same_sign(l1, l2, l3, l4, lam_min):
    t = lam_min * (np.abs(l1) + np.abs(l2) + np.abs(l3) + np.abs(l4))
    t = np.maximum(t, 1e-12)
    pos = (l1 > t) & (l2 > t) & (l3 > t) & (l4 > t)
    neg = (l1 < -t) & (l2 < -t) & (l3 < -t) & (l4 < -t)
    return pos | neg


def spanning_quadruples(v: np.ndarray, lam_min: float):
    """Yield (Q, 4) local index rows i<j<k<l of 4-subsets of v (k, 3) that positively span
    R^3, in lexicographic order, chunk by chunk, with the count of subsets tested.

    Small sets test all C(k,4) subsets in one array. Large sets fix i, take (j, k) pairs
    in chunks and test every l against the triple with three matrix products (the cone
    opposite the triple), so memory stays at CHUNK_ELEMENTS whatever |V| (never |V|^4).
    Callers may stop between chunks (time limit, grasp cap).
    """
    k = len(v)
    if k < 4:
        return
    if k <= SMALL_SET:
        q = _all_quads(k)
        ok = positively_spanning(v[q[:, 0]], v[q[:, 1]], v[q[:, 2]], v[q[:, 3]], lam_min)
        yield q[ok], len(q)
        return
    vt = v.T
    lidx = np.arange(k)
    pair_chunk = max(1, CHUNK_ELEMENTS // k)
    for i in range(k - 3):
        jj, kk = np.triu_indices(k - i - 1, 1)
        jj, kk = jj + i + 1, kk + i + 1
        keep = kk < k - 1
        jj, kk = jj[keep], kk[keep]
        for s in range(0, len(jj), pair_chunk):
            j, kq = jj[s:s + pair_chunk], kk[s:s + pair_chunk]
            vi, vj, vk = v[i], v[j], v[kq]
            a = np.cross(vj, vk)
            b = np.cross(vi[None, :], vk)
            c = np.cross(vi[None, :], vj)
            l1 = a @ vt
            l2 = -(b @ vt)
            l3 = c @ vt
            l4 = -(a @ vi)[:, None]
            ok = _same_sign(l1, l2, l3, l4, lam_min) & (lidx[None, :] > kq[:, None])
            r, l = np.nonzero(ok)
            tested = int(np.sum(k - 1 - kq))
            yield (np.stack([np.full(len(r), i), j[r], kq[r], l], axis=1), tested)


@register_planner(*CONCURRENT_STRATEGIES)
class ConcurrentPlanner(Planner):
    """Watcharawisetkul's concurrent-grasp planner with one concurrent-point strategy.

    Settings come from the PlanConfig (cone_edges, angle_margin, span_margin,
    max_members, grasps_per_point, enumerate_limit, medial_retries, max_iterations,
    max_grasps, grasp_selection, time_limit_s). Per concurrent point every 4-subset of
    its cone members is tested (line 5 of Watcharawisetkul's algorithm) unless there are
    more than ``enumerate_limit`` of them; then that many 4-subsets are drawn uniformly and the
    positively spanning ones kept (an unbiased sample; ``spanning_estimate`` adds the
    estimated full count), so no member is ever dropped unless ``max_members`` asks.

    Extra stats: ``empty_points`` (fewer than 4 members), ``members_capped``,
    ``points_sampled`` (points sampled instead of enumerated), ``spanning_estimate``
    (positively spanning 4-subsets over all points: exact where enumerated, estimated
    where sampled), ``mean_members``; medial_point adds ``medial_valid``,
    ``centres_pool``, ``centres_tried``, ``centres_used`` and ``centres_replaced``.
    """

    spreads = True

    def __init__(self, config) -> None:
        if config.strategy not in CONCURRENT_STRATEGIES:
            raise PlannerError(f"unknown concurrent strategy {config.strategy!r}; valid: "
                               f"{', '.join(CONCURRENT_STRATEGIES)}")
        super().__init__(config)

    def effective_mu(self, mu: float | None = None) -> float:
        """Coefficient of the circle inscribed in the m-edge inscribed polygon, shrunk."""
        cfg = self.config
        mu = cfg.mu if mu is None else mu
        return float(mu) * np.cos(np.pi / cfg.cone_edges) * (1.0 - cfg.angle_margin)

    def prepare(self, obj, samples):
        """The concurrent-point sampler and its stats (outside the planning budget)."""
        return self._point_sampler(obj, samples, self.effective_mu(),
                                   MIN_DISTANCE_REL * float(obj.rho))

    def _point_sampler(self, obj, samples, mu_eff: float, min_d: float):
        """A function rng -> (3,) concurrent point, and preprocessing stats."""
        if self.strategy == "uniform":
            lo, hi = np.asarray(obj.bounds, float)
            return (lambda rng: rng.uniform(lo, hi)), {}
        if self.strategy == "near_cm":
            com = np.asarray(obj.center_mass, float)
            sigma = np.asarray(obj.extents, float) * NEAR_CM_SIGMA_FRACTION
            return (lambda rng: rng.normal(com, sigma)), {}
        t = time.perf_counter()
        centres, st = medial_pool(samples, mu_eff, min_d)
        st["medial_s"] = time.perf_counter() - t
        return (lambda rng: centres[rng.integers(len(centres))]), st

    def _run(self, obj, samples, rng, deadline, acc: GraspAccumulator):
        cfg = self.config
        pts = np.asarray(samples.points, float)
        nrm = np.asarray(samples.normals, float)
        mu_eff = self.effective_mu()
        min_d = MIN_DISTANCE_REL * float(obj.rho)
        sample_point, stats = self._prepared
        stats = dict(stats)
        medial = self.strategy == "medial_point"
        stats.update(candidates=0, prefilter_passed=0, empty_points=0, members_capped=0,
                     points_sampled=0, points_k_drawn=0, unspannable_points=0,
                     spanning_estimate=0.0, cone_edges=cfg.cone_edges,
                     mu_effective=mu_eff, max_members=cfg.max_members or 0,
                     grasps_per_point=cfg.grasps_per_point or 0,
                     enumerate_limit=cfg.enumerate_limit)
        if medial:
            stats.update(centres_tried=0, centres_used=0, centres_replaced=0)
        self._members_total = 0
        stopped = STOP_TIME
        while not acc.full:
            if cfg.max_iterations is not None and stats["candidates"] >= cfg.max_iterations:
                stopped = STOP_ITERATIONS
                break
            if acc.time_up(deadline):
                break
            stats["candidates"] += 1
            for attempt in range(1 + (cfg.medial_retries if medial else 0)):
                p = sample_point(rng)
                spanning, timed_out = self._point(p, pts, nrm, mu_eff, min_d, rng, deadline,
                                                  acc, stats, self._quota(acc, stats))
                if medial:
                    stats["centres_tried"] += 1
                    stats["centres_replaced"] += attempt > 0
                    stats["centres_used"] += spanning > 0
                # A medial centre that yields nothing is replaced (within the time budget):
                # a centre is a scarce, precomputed candidate, while the other strategies
                # simply sample their next point as Watcharawisetkul's loop does.
                if spanning > 0 or timed_out or acc.full or acc.time_up(deadline):
                    break
            if timed_out:
                break
        stats["stopped_by"] = stopped
        stats["mean_members"] = self._members_total / max(stats["candidates"], 1)
        return stats

    def _quota(self, acc: GraspAccumulator, stats: dict) -> int | None:
        """The most grasps the next point may give: grasps_per_point, and with
        enough_grasps the distinct grasps still missing spread evenly over the points
        left of the iteration budget (all of them at once without one), so that the
        enough_grasps candidates come from every point the budget allows, as max_grasps'
        "spread" did, at the cost of drawing them (``_point_k``) instead of enumerating
        every point."""
        cfg = self.config
        if cfg.enough_grasps is None:
            return cfg.grasps_per_point
        need = max(cfg.enough_grasps - acc.tracker.count, 1)
        left = (cfg.max_iterations - stats["candidates"] + 1
                if cfg.max_iterations is not None else 1)
        share = -(-need // max(left, 1))
        return share if cfg.grasps_per_point is None else min(share, cfg.grasps_per_point)

    def _point(self, p, pts, nrm, mu_eff, min_d, rng, deadline, acc, stats, k_want=None):
        """Enumerate (or sample) one concurrent point's positively spanning 4-subsets into
        ``acc`` (at most ``k_want`` of them, drawn, when given: ``_point_k``). Returns
        (spanning subsets found, whether the time limit cut it)."""
        cfg = self.config
        idx, v = cone_membership(p, pts, nrm, mu_eff, min_d)
        self._members_total += len(idx)
        if len(idx) < 4:
            stats["empty_points"] += 1
            return 0, False
        # Random order (and cap): diversity of the first grasps, deterministic by rng.
        order = rng.permutation(len(idx))
        if cfg.max_members is not None and len(order) > cfg.max_members:
            order = order[: cfg.max_members]
            stats["members_capped"] += 1
        idx, v = idx[order], v[order]
        total = comb(len(idx), 4)
        if not spans_r3(v):
            # No 4-subset can positively span: skip the C(k, 4) tests (the l_shape's
            # second near_cm point of seed 4 drew 2 M subsets, ~1 s, for nothing).
            stats["unspannable_points"] += 1
            if k_want is None and total > cfg.enumerate_limit:
                _skip_draws(rng, len(idx), cfg.enumerate_limit)
            return 0, False
        if k_want is not None:
            return self._point_k(p, idx, v, total, rng, deadline, acc, stats, k_want)
        if total <= cfg.enumerate_limit:
            chunks = spanning_quadruples(v, cfg.span_margin)
        else:
            stats["points_sampled"] += 1
            chunks = sampled_quadruples(v, cfg.span_margin, cfg.enumerate_limit, rng)
        spanning, tested, timed_out = 0, 0, False
        for quads, n_tested in chunks:
            stats["prefilter_passed"] += n_tested
            tested += n_tested
            spanning += len(quads)
            acc.add(idx[quads], concurrent=p, iteration=stats.get("candidates", 0))
            if acc.full:
                break
            if acc.time_up(deadline):  # safety cap, between chunks
                timed_out = True
                break
        if not timed_out and not acc.full:
            # Exact where enumerated; the sampled fraction times C(k, 4) where sampled.
            stats["spanning_estimate"] += (spanning if total <= cfg.enumerate_limit
                                           else spanning / max(tested, 1) * total)
        return spanning, timed_out

    def _point_k(self, p, idx, v, total, rng, deadline, acc, stats, k_want=None):
        """K = ``k_want`` (grasps_per_point, or enough_grasps' share: ``_quota``): a
        uniform random K of the point's positively spanning 4-subsets (all of them if
        fewer), at no more than about one enumeration's cost.

        Uniform draws, the first K distinct spanning ones kept (successive distinct
        draws are a uniform sample without replacement), stop as soon as K are found:
        about K / (spanning fraction) draws instead of all C(k, 4) subsets. Where the
        draws do not reach K within ``total / K_DRAW_FRACTION``
        (few spanning subsets: a draw costs ~4 enumerated
        subsets, so at most ~1/4 of an enumeration), an enumerable point is enumerated
        and K picked from all of it; a sampled point keeps drawing up to
        enumerate_limit, as a plain sampled point does. A time limit inside the point
        keeps what was found (as plain enumeration does).
        """
        cfg = self.config
        k_want = cfg.grasps_per_point if k_want is None else k_want
        lam = cfg.span_margin
        sampled = total > cfg.enumerate_limit
        if len(idx) <= SMALL_SET:  # one array of <= C(32, 4) subsets: enumerate
            return self._enumerate_k(p, idx, v, total, rng, deadline, acc, stats, k_want)
        budget = cfg.enumerate_limit if sampled else max(1, total // K_DRAW_FRACTION)
        keys_found: list[np.ndarray] = []
        quads_found: list[np.ndarray] = []
        n_found, drawn, spanning_draws, timed_out = 0, 0, 0, False
        chunk = K_FIRST_CHUNK
        while drawn < budget and n_found < k_want:
            size = min(chunk, budget - drawn)
            q = np.sort(random_quadruples(rng, len(v), size), axis=1)
            ok = positively_spanning(v[q[:, 0]], v[q[:, 1]], v[q[:, 2]], v[q[:, 3]], lam)
            drawn += size
            stats["prefilter_passed"] += size
            q = q[ok]
            spanning_draws += len(q)
            if len(q):
                keys = quad_keys(q, len(v))
                _, first = np.unique(keys, return_index=True)
                first.sort()
                q, keys = q[first], keys[first]
                if keys_found:
                    new = ~np.isin(keys, np.concatenate(keys_found))
                    q, keys = q[new], keys[new]
                q, keys = q[: k_want - n_found], keys[: k_want - n_found]
                keys_found.append(keys)
                quads_found.append(q)
                n_found += len(q)
            if n_found < k_want and acc.time_up(deadline):
                timed_out = True
                break
            chunk = min(2 * chunk, SAMPLE_CHUNK)
        if n_found < k_want and not sampled and not timed_out:
            # Few spanning subsets: enumerate them all (exact), as without the cap.
            return self._enumerate_k(p, idx, v, total, rng, deadline, acc, stats, k_want)
        if sampled:
            stats["points_sampled"] += 1
        if n_found >= k_want:
            stats["points_k_drawn"] += 1
        if not timed_out:
            stats["spanning_estimate"] += spanning_draws / max(drawn, 1) * total
        if n_found:
            acc.add(idx[np.concatenate(quads_found)], concurrent=p,
                    iteration=stats.get("candidates", 0))
        return n_found, timed_out

    def _enumerate_k(self, p, idx, v, total, rng, deadline, acc, stats, k_want=None):
        """Every positively spanning 4-subset of the point, then a uniform random K of
        them in generation order (the grasps_per_point path for points that have few)."""
        cfg = self.config
        k_want = cfg.grasps_per_point if k_want is None else k_want
        kept, spanning, timed_out = [], 0, False
        for quads, n_tested in spanning_quadruples(v, cfg.span_margin):
            stats["prefilter_passed"] += n_tested
            spanning += len(quads)
            kept.append(quads)
            if acc.time_up(deadline):  # safety cap, between chunks: keep what was found
                timed_out = True
                break
        if not timed_out:
            stats["spanning_estimate"] += spanning
        if spanning:
            quads = np.concatenate(kept)
            if len(quads) > k_want:
                pick = np.sort(rng.choice(len(quads), k_want, replace=False))
                quads = quads[pick]
            acc.add(idx[quads], concurrent=p, iteration=stats.get("candidates", 0))
        return spanning, timed_out


def _skip_draws(rng: np.random.Generator, k: int, draws: int) -> None:
    """Consume exactly the random numbers sampled_quadruples(v (k, 3), draws) would, without
    testing anything (~1/12 of its time): skipping a point that cannot span then leaves
    the Generator where testing the point would have, so every later point, and every
    sweep's grasps, are the same with or without the skip."""
    for s in range(0, int(draws), SAMPLE_CHUNK):
        size = min(SAMPLE_CHUNK, int(draws) - s)
        for j in range(4):  # random_quadruples: one bounded draw per column
            rng.integers(0, k - j, size=size)


def sampled_quadruples(v: np.ndarray, lam_min: float, draws: int, rng: np.random.Generator):
    """Yield (Q, 4) local index rows of uniformly drawn 4-subsets of v (k, 3) that
    positively span R^3, chunk by chunk, with the count drawn: an unbiased sample of
    the positively spanning subsets when there are too many to enumerate."""
    k = len(v)
    for s in range(0, int(draws), SAMPLE_CHUNK):
        q = np.sort(random_quadruples(rng, k, min(SAMPLE_CHUNK, int(draws) - s)), axis=1)
        ok = positively_spanning(v[q[:, 0]], v[q[:, 1]], v[q[:, 2]], v[q[:, 3]], lam_min)
        yield q[ok], len(q)


# Directions every member set is checked against (Fibonacci sphere), besides its own
# least-spread axis and the opposite of its mean direction.
_POOL_DIRECTIONS = 32
_POOL_CHUNK_ELEMENTS = 1 << 21  # bound on centres x samples per chunk
_POOL_CACHE: dict[tuple, tuple[np.ndarray, dict]] = {}
_POOL_CACHE_MAX = 32


def _fibonacci_sphere(m: int) -> np.ndarray:
    i = np.arange(m) + 0.5
    z = 1.0 - 2.0 * i / m
    phi = np.pi * (1.0 + 5 ** 0.5) * i
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def medial_pool(samples, mu_eff: float, min_d: float) -> tuple[np.ndarray, dict]:
    """The medial centres worth sampling, cached per sample set and mu_eff.

    A centre can yield a concurrent grasp only if its cone members' inward directions
    positively span R^3, i.e. no closed half-space holds them all. Kept: valid medial
    centres with >= 4 members that leave no empty half-space along any tested direction
    (32 Fibonacci directions, the least-spread principal axis of the members in both
    senses, and the opposite of their mean) - a necessary condition, checked for all
    centres at once. It removes e.g. the centres of a cone's base-side medial sheet (seen
    only from the base and one side patch) and a facet-sampled cylinder's axis points
    seen from one ring of coplanar directions. Falls back to all valid centres (then all
    centres) when none passes, so a run still counts its points.
    """
    from harness.geometry.medial import cached_medial_axis
    key = (samples.key, round(float(mu_eff), 12), float(min_d))
    hit = _POOL_CACHE.get(key)
    if hit is not None:
        return hit
    ma = cached_medial_axis(samples)
    pts = np.asarray(samples.points, float)
    nrm = np.asarray(samples.normals, float)
    cand = ma.valid_centers
    cos_min = 1.0 / np.sqrt(1.0 + mu_eff * mu_eff)
    fib = _fibonacci_sphere(_POOL_DIRECTIONS)
    good = np.zeros(len(cand), bool)
    chunk = max(1, _POOL_CHUNK_ELEMENTS // max(len(pts), 1))
    for s in range(0, len(cand), chunk):
        c = cand[s:s + chunk]
        d = c[:, None, :] - pts[None, :, :]  # (C, S, 3) sample -> centre
        dist = np.linalg.norm(d, axis=2)
        far = dist > min_d
        cos = -np.einsum("csj,sj->cs", d, nrm) / np.where(far, dist, 1.0)
        inside = far & (np.abs(cos) > cos_min)
        # Members only from here (a few % of the pairs): rows sorted by centre.
        r, col = np.nonzero(inside)
        count = np.bincount(r, minlength=len(c))
        if not np.any(count >= 4):
            continue
        v = d[r, col] / dist[r, col, None] * np.sign(cos[r, col])[:, None]
        # Per-centre test directions: the smallest principal axis of the members (both
        # senses) and the opposite of their mean direction, then the fixed set.
        m = np.zeros((len(c), 3, 3))
        for i in range(3):
            for j in range(3):
                m[:, i, j] = np.bincount(r, weights=v[:, i] * v[:, j], minlength=len(c))
        _, vecs = np.linalg.eigh(m)
        e = vecs[:, :, 0]
        mean = np.stack([np.bincount(r, weights=v[:, i], minlength=len(c))
                         for i in range(3)], axis=1)
        mean /= np.maximum(np.linalg.norm(mean, axis=1), 1e-300)[:, None]
        present = np.flatnonzero(count > 0)  # one segment per centre with members
        starts = np.searchsorted(r, present)
        ok = count[present] >= 4
        # One direction at a time: (members,) dot products, never (members, directions)
        # (that array is ~160 MB on a sphere, where every sample sees every centre).
        for u in (e, -e, -mean):
            dots = np.einsum("mj,mj->m", u[r], v)
            ok &= np.maximum.reduceat(dots, starts) > 1e-6  # strictly positive support
        for u in fib:
            ok &= np.maximum.reduceat(v @ u, starts) > 1e-6
        good[s + present] = ok
    stats = {"medial_valid": int(ma.valid.sum()), "centres_pool": int(good.sum())}
    centres = cand[good]
    if len(centres) == 0:
        centres = cand if len(cand) else ma.centers
    centres = np.ascontiguousarray(centres)
    centres.setflags(write=False)
    if len(_POOL_CACHE) >= _POOL_CACHE_MAX:
        _POOL_CACHE.pop(next(iter(_POOL_CACHE)))
    _POOL_CACHE[key] = (centres, stats)
    return centres, dict(stats)
