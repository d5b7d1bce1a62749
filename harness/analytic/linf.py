"""Ferrari-Canny epsilon of the Linf GWS (each normal force <= 1) with linearised cones.

The Linf GWS is the Minkowski sum of the four pyramids conv({0} u {w_ij}_j); its support
function is ``h(u) = sum_i max(0, max_j w_ij . u)``. Its full hull (9^4 = 6561 sums, ~4e5
facets in 6-D) takes seconds per grasp, so eps is found by refining an inner hull with
Minkowski support points until the certified relative gap is below LINF_TOL. Scoring uses
:class:`LinfRefiner`: a start simplex per grasp (:func:`simplex_start`) and 64 grasps'
hulls grown in lock step (harness.analytic.hull_batch; docs/metrics.md, "eps_Linf in lock
step"). :func:`eps_linf_one` is the one-grasp form from the L1 hull the force-closure test
built (harness.analytic.hull.inradius), and the fallback for any grasp the batch leaves.
"""

from __future__ import annotations

import numpy as np

from harness.analytic.hull import inradius

LINF_TOL = 1e-11  # certified relative gap of eps_linf (tests: 1e-9 vs the full 9^4 hull)
LINF_BATCH = 1  # facets refined per round (fewest seconds with the incremental hull)


def minkowski_support(w: np.ndarray):
    """Support function of sum_i conv({0} u w[i]) for w (k, m, 6)."""
    k, m = w.shape[:2]
    flat = np.ascontiguousarray(w.reshape(k * m, -1))
    base = (np.arange(k) * m)[None, :]

    def support(u):
        # called once per refinement round: a few whole-array steps (take_along_axis and
        # an einsum here cost ~0.1 ms a call, more than the arithmetic)
        vals = (u @ flat.T).reshape(len(u), k, m)  # (d, k, m)
        best = vals.max(axis=2)
        pos = best > 0
        pick = flat[base + vals.argmax(axis=2)]  # (d, k, 6)
        return np.where(pos, best, 0.0).sum(axis=1), (pick * pos[..., None]).sum(axis=1)[:, None]

    return support


def eps_linf_one(w: np.ndarray, l1_hull=None, tol: float | None = None) -> float:
    """eps of the Minkowski sum of the per-contact hulls conv({0} u edges), w (k, m, 6)."""
    return inradius(w.reshape(-1, 6), minkowski_support(w), LINF_TOL if tol is None else tol,
                    batch=LINF_BATCH, hull=l1_hull)


LINF_SLOTS = 64  # hulls grown in lock step (HullBatch): each step's numpy calls serve 64
LINF_MAX_ROUNDS = 150  # refinement rounds of the batch before a grasp goes to eps_linf_one


def simplex_start(w: np.ndarray, l1_hull) -> np.ndarray | None:
    """A 6-simplex (7, 6) inside the Linf GWS with the origin strictly inside, or None.

    The L1 hull's facet nearest the origin (6 wrenches x_i, offset eps_l1 > 0, centroid
    c; the nearest of the four nearest whose vertices are affinely independent: qhull's
    triangulated output can hold flat simplices of coplanar wrenches) and the point q =
    -t c where the ray from the origin away from c leaves the L1 hull: q lies in the L1
    hull (so in the Linf GWS) and 0 = (q + t sum x_i / 6) / (1 + t) with every weight
    positive, so the origin is strictly inside. w (4 m, 6) the grasp's wrenches."""
    eq = l1_hull.equations
    def independent(j):
        # the facet's plane misses the origin, so affinely independent = linearly: |det|
        # against the product of the row lengths (Hadamard's bound, 1 when orthogonal)
        F = l1_hull.points[l1_hull.simplices[j]]
        return F, abs(np.linalg.det(F)) > 1e-9 * np.prod(np.sqrt(np.einsum("ij,ij->i", F, F)))

    F, ok = independent(int(np.argmax(eq[:, -1])))
    if not ok:  # rare: the next three nearest
        for j in np.argsort(-eq[:, -1])[1:4]:
            F, ok = independent(j)
            if ok:
                break
        else:
            return None
    c = F.mean(axis=0)
    # the ray x = -t c meets facet n . x = off at t = off / (-n . c), for n . c < 0
    nc = eq[:, :-1] @ c
    away = nc < 0
    if not away.any():
        return None
    t = float(np.min(eq[away, -1] / nc[away]))
    if not t > 0:
        return None
    return np.vstack([F, -t * c])


def eps_linf_batch(w: np.ndarray, starts, tol: float | None = None) -> np.ndarray:
    """eps_linf of many FC grasps at once, w (n, k, m, 6); ``starts``: per grasp its
    :func:`simplex_start`, its L1 hull, or None (then computed by eps_linf_one).
    See :class:`LinfRefiner`."""
    w = np.asarray(w, float)
    r = LinfRefiner(tol)
    r.feed(np.arange(len(w)), w, starts)
    out = np.zeros(len(w))
    for key, e in r.finish().items():
        out[key] = e
    return out


class LinfRefiner:
    """Certified eps_linf of FC grasps fed in any number of lots, LINF_SLOTS at a time.

    The same refinement as :func:`eps_linf_one` (inner polytope of Minkowski support
    points; stop when its nearest facet's offset b and the smallest support value U seen
    agree to ``tol``; the value is the checked lower bound), but started from a simplex
    (:func:`simplex_start`) instead of the 32-wrench L1 hull (~300 facets instead of
    ~1,300 while refining) and with LINF_SLOTS grasps grown in lock step
    (:class:`harness.analytic.hull_batch.HullBatch`): a finished grasp's slot takes the
    next one waiting, and grasps still refining when a lot is done go on with the next
    lot, so the batch stays full until :meth:`finish`. A grasp whose start, step or check
    is degenerate, or that needs more than LINF_MAX_ROUNDS points, is computed by
    eps_linf_one instead: the same value to the tolerance, and which way a grasp goes
    depends on that grasp alone (never on the others in the batch).
    """

    def __init__(self, tol: float | None = None, slots: int = LINF_SLOTS):
        from harness.analytic.hull_batch import HullBatch

        self.tol = LINF_TOL if tol is None else float(tol)
        # the facet arrays start uninitialised: a refiner that gets few grasps (or none)
        # costs no more for its 64 slots
        self.H = HullBatch(int(slots), 6, capacity=2048, max_points=LINF_MAX_ROUNDS)
        self.slot_key = np.full(self.H.g, -1, np.int64)  # the grasp in each slot (-1: empty)
        self.slot_w: list = [None] * self.H.g
        self.upper = np.full(self.H.g, np.inf)
        self.queue: list = []  # (key, w (k, m, 6), simplex), taken from the end
        self.left: list = []  # (key, w) for eps_linf_one
        self.out: dict[int, float] = {}

    def feed(self, keys, w: np.ndarray, starts) -> None:
        """Queue grasps ``keys`` (ints, returned by finish) with wrenches w (n, k, m, 6)
        and starts as for :func:`eps_linf_batch`; refines while every slot can be kept
        busy (the rest waits for the next lot or :meth:`finish`)."""
        w = np.asarray(w, float)
        lots = []
        for key, x, s in zip(keys, w, starts, strict=True):
            flat = x.reshape(-1, 6)
            if s is not None and not isinstance(s, np.ndarray):
                s = simplex_start(flat, s)
            if s is None:
                self.left.append((int(key), x))
            else:
                lots.append((int(key), x, s))
        self.queue[:0] = lots[::-1]
        self._run(drain=False)

    def finish(self) -> dict[int, float]:
        """Refine everything queued; {key: eps_linf} of every grasp fed."""
        self._run(drain=True)
        for key, x in self.left:
            self.out[key] = eps_linf_one(x, None, self.tol)
        self.left.clear()
        return self.out

    def _run(self, drain: bool) -> None:
        H, tol = self.H, self.tol
        while True:
            # fill the empty slots (and those whose hull broke) with the next grasps
            free = np.flatnonzero(self.slot_key < 0)
            take = [self.queue.pop() for _ in range(min(len(free), len(self.queue)))]
            if take:
                slots = free[:len(take)]
                for s, (key, x, _) in zip(slots, take, strict=True):
                    self.slot_key[s], self.slot_w[s] = key, x
                self.upper[slots] = np.inf
                H.reset(slots, np.stack([t[2] for t in take]))
            act = np.flatnonzero(self.slot_key >= 0)
            if not len(act) or (not drain and len(act) < H.g):
                return  # (the refill above left slots empty: the queue is empty)
            self._round(act, tol)

    def _round(self, act: np.ndarray, tol: float) -> None:
        H = self.H
        w = np.stack([self.slot_w[s] for s in act])  # (a, k, m, 6)
        a, k, m = w.shape[:3]
        b, u = H.nearest(act)
        vals = np.einsum("gjd,gd->gj", w.reshape(a, k * m, 6), u).reshape(a, k, m)
        best = vals.max(axis=2)
        pos = best > 0
        pick = np.take_along_axis(w, vals.argmax(axis=2)[..., None, None], axis=2)[:, :, 0]
        h = np.where(pos, best, 0.0).sum(axis=1)
        z = (pick * pos[..., None]).sum(axis=1)
        inside = b > 0
        H.broken[act[~inside]] = True  # the simplex start holds the origin: never here
        up = self.upper[act] = np.minimum(self.upper[act], h)
        stop = inside & ((up - b <= tol * up) | ~(h > b + 1e-12 * np.maximum(1.0, np.abs(b))))
        go = inside & ~stop & ~H.broken[act] & (H.npts[act] < H.Q)
        H.compact()
        H.reserve(act[go])
        added = H.add(act[go], z[go])
        # a support point on the hull already: nothing left to refine in that normal
        stop[np.flatnonzero(go)[~added]] = True
        fin = act[stop & ~H.broken[act]]
        e = H.lower_bounds(fin)
        for s, v in zip(fin, e, strict=True):
            if np.isfinite(v):
                self.out[int(self.slot_key[s])] = max(float(v), 0.0)
            else:
                self.left.append((int(self.slot_key[s]), self.slot_w[s]))
            self._free(s)
        # broken hulls, and those out of points: left to eps_linf_one
        for s in act[(H.broken[act] | (H.npts[act] >= H.Q)) & (self.slot_key[act] >= 0)]:
            self.left.append((int(self.slot_key[s]), self.slot_w[s]))
            self._free(s)

    def _free(self, s) -> None:
        self.slot_key[s] = -1
        self.slot_w[s] = None
