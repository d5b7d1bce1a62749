"""Common grasp over a set of objects (OCOG, seed 001): features, similarity join, cover.

Seed 001 (Sintov et al.) maps every feasible grasp of every object (force closure,
quality ``>= Q0``) to a frame-invariant feature vector, joins the objects' feasible sets
with a k-d tree under hyper-rectangle tolerances, and classifies the joined vectors into
the fewest grasp configurations that cover all objects. This module is that search for
four contacts; planning, scoring and simulation live elsewhere (harness.experiment.common).

**Feature vector** (``FEATURE_DIM`` = 18) of four contacts in a canonical order
``(p0, p1, p2, p3)``:

- the six contact distances ``d01 d02 d03 d12 d13 d23`` (m), stored as ``log d`` so that
  "within +-t %" is a box of the same width at every size;
- for each contact i the three angles (rad) between its outward normal and the edges
  ``p_j - p_i`` to the other contacts (j in canonical order): the normal's direction
  relative to the polytope, independent of any frame.

Six distances fix the tetrahedron up to reflection; the canonical order is chosen with a
positive orientation (``det[p1-p0, p2-p0, p3-p0] > 0``), so the vector determines the
grasp up to a proper rigid motion (a mirrored grasp is a different gripper).

**Canonical order** (seed 001: "we always choose the longest edge ... for a polytope its
largest area facet"): the face ``(p0, p1, p2)`` is the largest-area face, ``p0 p1`` its
longest edge, ``p3`` the apex; the orientation then fixes which end of the edge is p0.
Of the 24 orders of four contacts 12 are positively oriented (the rotation group of the
tetrahedron); ties (equal areas or edges up to ``TIE_REL``) go to the order whose
feature vector is lexicographically smallest, which depends only on the grasp, never
on the order its contacts were given in. Near-ties (within the join tolerance) would
put two grasps that match into different orders, so the query side of the join also
tries every order whose face and edge are within the tolerance of the largest
(:func:`near_tie_orders`).

**Join**: the tree side is one vector per grasp; the query side its near-tie orders;
coordinates are normalised so that the tolerance box is the unit box, and a dual-tree
range search (``cKDTree.sparse_distance_matrix(p=inf, r=1)``: a Chebyshev ball = the
hyper-rectangle) over the six log-distances returns the candidates (a k-d tree prunes
poorly in 18 dimensions; see :func:`join_sets`); the exact test then checks
``|d_b - d_a| <= t d_a`` per distance (the box in log space is slightly wider on one
side) and every angle within ``angle_tol``. Default angle tolerance: the friction cone's
half-angle ``atan(mu)`` (seed 001: "the normals at the contact points will be inside a
friction cone").

**Cover**: a configuration is a feasible grasp of one object (the anchor) expressed in
its canonical frame; it covers every object that has a feasible grasp within the
tolerances of it. One configuration covering every object is a common grasp; otherwise
greedy minimum set cover (ln-n approximation; exact for up to two picks). Configurations
are ranked by the minimum epsilon over the objects they cover (each object's best
matched grasp). Anchors are scored level by level (how many objects their matches
reach), lower levels only while they can change the greedy cover (:func:`find_common`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from itertools import permutations

import numpy as np

from harness.core.errors import ConfigError, HarnessError

FEATURE_DIM = 18
EDGES = ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))
TIE_REL = 1e-9  # areas / lengths equal up to this (relative) are ties, broken by the vector
JOIN_DIMS = 6  # the join's trees index the six log-distances (see join_sets)
SINGLE_BLOCK = 256  # grasps scored at a time for an object that matched nothing
DEGENERATE_REL = 1e-9  # |signed volume| below this * (longest edge)^3: a flat grasp

# The 24 orders of four contacts, even permutations first (they keep the orientation).
_ALL = np.array(list(permutations(range(4))), dtype=np.int64)


def _parity(p) -> int:
    p = list(p)
    s = 0
    for i in range(4):
        for j in range(i + 1, 4):
            s += p[i] > p[j]
    return s % 2


_EVEN = np.array([p for p in _ALL if _parity(p) == 0], dtype=np.int64)  # (12, 4)
_ODD = np.array([p for p in _ALL if _parity(p) == 1], dtype=np.int64)


class NoCommonGraspError(HarnessError):
    """No configuration is common to two or more of the objects (or none is feasible)."""


@dataclass(frozen=True)
class CommonConfig:
    """Tolerances and thresholds of the common-grasp search (seed 001 defaults).

    distance_tol: relative tolerance on each of the six contact distances (0.05 = +-5 %).
    angle_tol_deg: tolerance on each normal-edge angle, degrees; 0 means the friction
        cone's half-angle atan(mu) (seed 001).
    mu: Coulomb coefficient the feasible sets were scored with (for angle_tol_deg = 0).
    q_min: Q0, the least eps_l1 of a feasible grasp.
    max_configs: at most this many configurations in the output ranking.
    """

    distance_tol: float = 0.05
    angle_tol_deg: float = 0.0
    mu: float = 0.5
    q_min: float = 0.1
    max_configs: int = 20

    def __post_init__(self) -> None:
        checks = (("distance_tol", self.distance_tol, 0.0, 0.5),
                  ("angle_tol_deg", self.angle_tol_deg, 0.0, 90.0),
                  ("mu", self.mu, 0.0, 10.0), ("q_min", self.q_min, 0.0, 1.0))
        for name, v, lo, hi in checks:
            if not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
                raise ConfigError(f"{name} = {v!r} is out of range; allowed [{lo}, {hi}]")
        if self.distance_tol <= 0:
            raise ConfigError(f"distance_tol = {self.distance_tol!r} is out of range; "
                              "allowed (0, 0.5]")
        if self.mu <= 0:
            raise ConfigError(f"mu = {self.mu!r} is out of range; allowed (0, 10]")
        if not isinstance(self.max_configs, int) or self.max_configs < 1:
            raise ConfigError(f"max_configs = {self.max_configs!r} is out of range; "
                              "allowed integers >= 1")

    @property
    def angle_tol_rad(self) -> float:
        """The normal-angle tolerance, rad (atan(mu) when angle_tol_deg is 0)."""
        if self.angle_tol_deg > 0:
            return math.radians(self.angle_tol_deg)
        return math.atan(self.mu)


# ---------------------------------------------------------------------------------------
# feature vectors
# ---------------------------------------------------------------------------------------
def _features_in_order(points: np.ndarray, normals: np.ndarray,
                       order: np.ndarray) -> np.ndarray:
    """(G, 18) features of grasps whose contacts are taken in ``order`` (G, 4)."""
    g = np.arange(len(points))[:, None]
    p = points[g, order]
    n = normals[g, order]
    d = np.stack([np.linalg.norm(p[:, j] - p[:, i], axis=1) for i, j in EDGES], axis=1)
    out = np.empty((len(p), FEATURE_DIM))
    out[:, :6] = np.log(np.maximum(d, 1e-300))
    k = 6
    for i in range(4):
        for j in range(4):
            if j == i:
                continue
            e = p[:, j] - p[:, i]
            e = e / np.maximum(np.linalg.norm(e, axis=1, keepdims=True), 1e-300)
            c = np.einsum("ij,ij->i", e, n[:, i])
            out[:, k] = np.arccos(np.clip(c, -1.0, 1.0))
            k += 1
    return out


def _oriented_orders(points: np.ndarray) -> np.ndarray:
    """(G, 12, 4): the positively oriented orders of each grasp's contacts."""
    a, b, c, d = (points[:, i] for i in range(4))
    vol = np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a)
    return np.where((vol >= 0)[:, None, None], _EVEN[None], _ODD[None])


_EDGE_ID = np.full((4, 4), -1, dtype=np.int64)
for _k, (_i, _j) in enumerate(EDGES):
    _EDGE_ID[_i, _j] = _EDGE_ID[_j, _i] = _k
# Face k of a tetrahedron: the three contacts other than k (its apex), and its edges.
_FACE_EDGES = np.array([[_EDGE_ID[a, b] for a, b in ((f[0], f[1]), (f[0], f[2]), (f[1], f[2]))]
                        for f in ([x for x in range(4) if x != k] for k in range(4))])


def _order_keys(points: np.ndarray, orders: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Face (p0 p1 p2) area and edge-ratio |p0p1| / longest edge of that face, (G, 12).

    From the six edge lengths and four face areas, looked up per order (an order's face is
    the one opposite its apex p3): the three orders on one face get bit-identical areas,
    and nothing is gathered per order (3x faster than per-order cross products).
    """
    lengths = np.stack([np.linalg.norm(points[:, j] - points[:, i], axis=1)
                        for i, j in EDGES], axis=1)  # (G, 6)
    areas = np.empty((len(points), 4))
    for k in range(4):
        a, b, c = (x for x in range(4) if x != k)
        areas[:, k] = 0.5 * np.linalg.norm(np.cross(points[:, b] - points[:, a],
                                                    points[:, c] - points[:, a]), axis=1)
    longest = lengths[:, _FACE_EDGES].max(axis=2)  # (G, 4) per face
    apex = orders[:, :, 3]
    area = np.take_along_axis(areas, apex, axis=1)
    e01 = np.take_along_axis(lengths, _EDGE_ID[orders[:, :, 0], orders[:, :, 1]], axis=1)
    return area, e01 / np.maximum(np.take_along_axis(longest, apex, axis=1), 1e-300)


def _quantised(x: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Round x / scale to TIE_REL so that equal-up-to-round-off values tie exactly."""
    return np.round(x / (scale * TIE_REL)).astype(np.float64)


def canonical_order(points, normals) -> np.ndarray:
    """(G, 4) canonical contact order of each grasp (see the module docstring).

    points, normals: (G, 4, 3) contact points (m, any frame) and outward unit normals.
    """
    points = np.asarray(points, float).reshape(-1, 4, 3)
    normals = np.asarray(normals, float).reshape(-1, 4, 3)
    orders = _oriented_orders(points)  # (G, 12, 4)
    return _canonical_choice(points, normals, orders, *_order_keys(points, orders))


def _canonical_choice(points, normals, orders, area, ratio) -> np.ndarray:
    """(G, 4): the canonical one of each grasp's oriented ``orders`` (G, 12, 4), given their
    face areas and edge ratios (:func:`_order_keys`)."""
    gsz = len(points)
    amax = area.max(axis=1, keepdims=True)
    scale_a = np.maximum(amax, 1e-300)
    # Candidates: the largest face (up to ties), its longest edge (up to ties).
    top = (_quantised(area, scale_a) == _quantised(amax, scale_a)) & \
        (_quantised(ratio, np.ones_like(ratio)) == _quantised(np.ones_like(ratio),
                                                              np.ones_like(ratio)))
    choice = np.argmax(top, axis=1)
    tied = np.flatnonzero(top.sum(axis=1) > 1)
    if len(tied):
        # Ties: the lexicographically smallest feature vector (quantised, so round-off in
        # a rigidly moved copy cannot flip the choice between tied orders).
        feats = _features_in_order(np.repeat(points[tied], 12, axis=0),
                                   np.repeat(normals[tied], 12, axis=0),
                                   orders[tied].reshape(-1, 4)).reshape(-1, 12, FEATURE_DIM)
        q = np.round(feats / 1e-7)
        alive = top[tied].copy()
        for k in range(FEATURE_DIM):
            col = np.where(alive, q[:, :, k], np.inf)
            alive &= col == col.min(axis=1, keepdims=True)
            if not (alive.sum(axis=1) > 1).any():
                break
        choice[tied] = np.argmax(alive, axis=1)
    return orders[np.arange(gsz), choice]


def grasp_features(points, normals) -> tuple[np.ndarray, np.ndarray]:
    """Frame- and order-invariant features of G four-contact grasps.

    points, normals: (G, 4, 3) contact points (m, any frame) and outward unit normals.
    Returns (features (G, 18): 6 log-distances (log m) then 12 normal-edge angles (rad),
    order (G, 4): the canonical contact order the features are taken in).
    """
    points = np.asarray(points, float).reshape(-1, 4, 3)
    normals = np.asarray(normals, float).reshape(-1, 4, 3)
    order = canonical_order(points, normals)
    return _features_in_order(points, normals, order), order


def _near_tie_keep(area: np.ndarray, ratio: np.ndarray, distance_tol: float) -> np.ndarray:
    """(G, 12) bool: the oriented orders :func:`near_tie_orders` keeps."""
    r = (1.0 - distance_tol) / (1.0 + distance_tol)
    return (area >= (r * r) * area.max(axis=1, keepdims=True) * (1 - 1e-9)) & \
        (ratio >= r * (1 - 1e-9))


def near_tie_orders(points, distance_tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Every oriented order of each grasp that a matching grasp could have as canonical.

    A grasp within ``distance_tol`` of this one has its largest face and longest edge
    where this grasp has a face of area >= ((1-t)/(1+t))^2 x the largest and an edge >=
    (1-t)/(1+t) x that face's longest (lengths scale by at most 1 +- t; an area roughly by
    their square). Returns (rows (K,), orders (K, 4)): grasp index and order of each.
    """
    points = np.asarray(points, float).reshape(-1, 4, 3)
    orders = _oriented_orders(points)
    rows, k = np.nonzero(_near_tie_keep(*_order_keys(points, orders), distance_tol))
    return rows, orders[rows, k]


# An order of four contacts as one small integer (base 4), and for each order the column
# of the canonical features that each of its features is: the features of a grasp taken
# in order q of its canonically ordered contacts are its canonical features gathered at
# _GATHER[_order_code(q)]. Exact: distance (i, j) in order q is the length of the edge
# (q_i, q_j), computed from the same two points (a reversed difference has the same
# squares), and angle (i, j) is contact q_i's normal against the edge to q_j, computed
# from the same operands.
_DIRECTED = [(i, j) for i in range(4) for j in range(4) if j != i]  # _features_in_order's
_CODE_WEIGHTS = np.array([64, 16, 4, 1], dtype=np.int64)
_GATHER = np.zeros((256, FEATURE_DIM), dtype=np.intp)
for _o in _ALL:
    _code = int(_o @ _CODE_WEIGHTS)
    for _k, (_i, _j) in enumerate(EDGES):
        _GATHER[_code, _k] = _EDGE_ID[_o[_i], _o[_j]]
    for _k, (_i, _j) in enumerate(_DIRECTED):
        _GATHER[_code, 6 + _k] = 6 + _DIRECTED.index((int(_o[_i]), int(_o[_j])))


def _order_code(orders: np.ndarray) -> np.ndarray:
    """(...,) uint8 code of each order (..., 4) (an index into _GATHER)."""
    return (np.asarray(orders, np.int64) @ _CODE_WEIGHTS).astype(np.uint8)


FEATURE_BLOCK = 1 << 15  # grasps per block of the feature pass (bounds its temporaries)


def _blocks(n: int) -> list[tuple[int, int]]:
    """Row ranges of about FEATURE_BLOCK grasps, none under half of it (every step of the
    feature pass is per grasp, so blocks give the same bits as one batch; the even split
    avoids single-grasp blocks, whose reductions NumPy may loop over differently)."""
    k = max(1, -(-n // FEATURE_BLOCK))
    edges = np.linspace(0, n, k + 1).round().astype(np.int64)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]


def feature_pass(points, normals, distance_tol: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Canonical features, canonical orders and near-tie orders of G grasps, in blocks.

    The same values as :func:`grasp_features` and :func:`near_tie_orders` (bit for bit),
    at a bounded working memory (the per-order temporaries of one block, not of all G
    grasps) and with each grasp's face areas and edges computed once for both. Returns
    (features (G, 18), orders (G, 4) int8, near-tie rows (K,) int32, near-tie orders (K,)
    uint8 codes relative to the canonical order: see :meth:`QuerySide.features`).
    points, normals may be :class:`SampledContacts` (gathered one block at a time).
    """
    if not isinstance(points, SampledContacts):
        points = np.asarray(points, float).reshape(-1, 4, 3)
        normals = np.asarray(normals, float).reshape(len(points), 4, 3)
    g = len(points)
    feats = np.empty((g, FEATURE_DIM))
    canon = np.empty((g, 4), np.int8)
    rows, codes = [], []
    for lo, hi in _blocks(g):
        p = np.asarray(points[lo:hi], float).reshape(-1, 4, 3)
        n = np.asarray(normals[lo:hi], float).reshape(-1, 4, 3)
        orders = _oriented_orders(p)
        area, ratio = _order_keys(p, orders)
        c = _canonical_choice(p, n, orders, area, ratio)
        feats[lo:hi] = _features_in_order(p, n, c)
        canon[lo:hi] = c
        r, k = np.nonzero(_near_tie_keep(area, ratio, distance_tol))
        inv = np.empty_like(c)
        np.put_along_axis(inv, c, np.arange(4)[None], axis=1)
        rel = np.take_along_axis(inv[r], orders[r, k], axis=1)  # positions in canonical
        rows.append((r + lo).astype(np.int32))
        codes.append(_order_code(rel))
        del orders, area, ratio, inv, rel
    if not rows:  # no grasps
        return feats, canon, np.zeros(0, np.int32), np.zeros(0, np.uint8)
    return feats, canon, np.concatenate(rows), np.concatenate(codes)


def feature_scale(config: CommonConfig) -> np.ndarray:
    """(18,) per-dimension half-widths of the tolerance box in feature units."""
    s = np.empty(FEATURE_DIM)
    # log(1 + t) < -log(1 - t): the wider side, so the box contains [1 - t, 1 + t].
    s[:6] = -math.log(1.0 - config.distance_tol)
    s[6:] = config.angle_tol_rad
    return s


def within_tolerance(fa: np.ndarray, fb: np.ndarray, config: CommonConfig) -> np.ndarray:
    """(K,) bool: grasp b within the tolerances of grasp a (a = the reference).

    Every distance ``|d_b - d_a| <= t d_a`` and every normal-edge angle within
    ``angle_tol``: seed 001's hyper-rectangle, per dimension.
    """
    ratio = np.exp(fb[:, :6] - fa[:, :6])
    tol = config.distance_tol
    eps = 1e-12
    ok_d = np.all((ratio >= 1.0 - tol - eps) & (ratio <= 1.0 + tol + eps), axis=1)
    ok_a = np.all(np.abs(fb[:, 6:] - fa[:, 6:]) <= config.angle_tol_rad + eps, axis=1)
    return ok_d & ok_a


# ---------------------------------------------------------------------------------------
# the join
# ---------------------------------------------------------------------------------------
class SampledContacts:
    """(G, 4, 3) contact coordinates kept as sample indices: ``table[indices]`` on demand.

    table: (S, 3) the object's surface samples (points or normals); indices: (G, 4) the
    sample of each contact. Indexing (``c[rows]``, ``c[row]``, ``c[lo:hi]``) and
    ``np.asarray(c)`` give the gathered float64 values, the very numbers a planner's
    GraspSet holds (it gathers them from the same samples), at 8 bytes a grasp (int16
    indices) instead of 96: 300,000 grasps of four objects keep 10 MB, not 230 MB.
    """

    def __init__(self, table: np.ndarray, indices: np.ndarray) -> None:
        self.table = np.ascontiguousarray(table, dtype=float).reshape(-1, 3)
        idx = np.asarray(indices).reshape(-1, 4)
        dtype = np.int16 if len(self.table) <= np.iinfo(np.int16).max else np.int32
        if len(idx) and (idx.min() < 0 or idx.max() >= len(self.table)):
            raise ConfigError(f"contact indices must be in [0, {len(self.table)}); got "
                              f"[{idx.min()}, {idx.max()}]")
        self.indices = idx.astype(dtype)

    def __len__(self) -> int:
        return len(self.indices)

    @property
    def shape(self) -> tuple[int, int, int]:
        return (len(self.indices), 4, 3)

    def __getitem__(self, key) -> np.ndarray:
        return self.table[self.indices[key]]

    def __array__(self, dtype=None, copy=None) -> np.ndarray:
        out = self.table[self.indices]
        return out if dtype is None else out.astype(dtype, copy=False)


@dataclass(frozen=True, eq=False)
class FeasibleSet:
    """The grasps of one object that may take part in a common grasp.

    points, normals: (G, 4, 3), object frame (m) and outward unit normals: arrays, or
        :class:`SampledContacts` (:meth:`from_samples`) that gather them on demand.
    eps: (G,) eps_l1 of each grasp, NaN where not scored yet (the search scores lazily
        through its ``score`` callback and keeps only eps >= q_min).
    """

    name: str
    points: np.ndarray | SampledContacts
    normals: np.ndarray | SampledContacts
    eps: np.ndarray | None = None

    def __post_init__(self) -> None:
        sampled = (isinstance(self.points, SampledContacts),
                   isinstance(self.normals, SampledContacts))
        if any(sampled) and not all(sampled):
            raise ConfigError("points and normals must both be SampledContacts or both "
                              "arrays")
        pts, nrm = self.points, self.normals
        if not all(sampled):
            pts = np.asarray(pts, float).reshape(-1, 4, 3)
            nrm = np.asarray(nrm, float).reshape(len(pts), 4, 3)
        elif len(pts) != len(nrm):
            raise ConfigError(f"{len(pts)} grasps of points but {len(nrm)} of normals")
        eps = (np.full(len(pts), np.nan) if self.eps is None
               else np.asarray(self.eps, float).reshape(len(pts)))
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "normals", nrm)
        object.__setattr__(self, "eps", eps)

    @classmethod
    def from_samples(cls, name: str, indices: np.ndarray, sample_points: np.ndarray,
                     sample_normals: np.ndarray, eps: np.ndarray | None = None
                     ) -> FeasibleSet:
        """A set whose contacts are surface samples: indices (G, 4) into sample_points /
        sample_normals (S, 3) (object frame, m; outward unit normals)."""
        return cls(name, SampledContacts(sample_points, indices),
                   SampledContacts(sample_normals, indices), eps)

    def __len__(self) -> int:
        return len(self.points)


JOIN_BLOCK = 1 << 17  # join candidates given the exact test at a time (~60 MB of gathers)


@dataclass(frozen=True, eq=False)
class QuerySide:
    """The query side of a join: every grasp of one set in each of its near-tie orders
    (:func:`near_tie_orders`), built once per object and reused against every other.

    rows: (K,) int32, the grasp row of each entry; codes: (K,) uint8, its order relative
    to the grasp's canonical order (an index into ``_GATHER``); feats: (G, 18) the set's
    canonical features (shared, not copied); tree: a cKDTree over the entries' first
    ``JOIN_DIMS`` scaled features (None when there are no entries).

    The entries' features are gathered from the canonical ones when needed
    (:meth:`features`: the same bits as computing them in that order), so a set of
    300,000 grasps does not hold its ~760,000 entries' 18 features (110 MB) all the time.
    """

    rows: np.ndarray
    codes: np.ndarray
    feats: np.ndarray
    tree: object

    @classmethod
    def build(cls, rows: np.ndarray, codes: np.ndarray, feats: np.ndarray,
              config: CommonConfig) -> QuerySide:
        from scipy.spatial import cKDTree
        rows, codes = np.asarray(rows, np.int32), np.asarray(codes, np.uint8)
        if len(rows) == 0:
            return cls(rows, codes, feats, None)
        data = np.empty((len(rows), JOIN_DIMS))
        scale = feature_scale(config)[:JOIN_DIMS]
        cols = _GATHER[:, :JOIN_DIMS]
        for lo in range(0, len(rows), JOIN_BLOCK):
            hi = lo + JOIN_BLOCK
            data[lo:hi] = feats[rows[lo:hi, None], cols[codes[lo:hi]]] / scale
        return cls(rows, codes, feats, cKDTree(data))

    def __len__(self) -> int:
        return len(self.rows)

    def features(self, entries: np.ndarray | None = None, dims: int = FEATURE_DIM
                 ) -> np.ndarray:
        """(len(entries), dims) features of these entries (default all) in their orders."""
        sel = slice(None) if entries is None else np.asarray(entries)
        return self.feats[self.rows[sel, None], _GATHER[:, :dims][self.codes[sel]]]

    def restrict(self, rows: np.ndarray, config: CommonConfig) -> QuerySide:
        """The entries of these grasp rows only (the same entries, in the same order, as
        building the side of those grasps alone), with a tree of their own."""
        keep = np.isin(self.rows, np.asarray(rows, np.int64))
        return QuerySide.build(self.rows[keep], self.codes[keep], self.feats, config)


def query_side(query: FeasibleSet, config: CommonConfig,
               rows: np.ndarray | None = None) -> QuerySide:
    """The query side of a join (:class:`QuerySide`) of ``query``'s grasps (only ``rows``
    when given)."""
    feats, _, qr, qc = feature_pass(query.points, query.normals, config.distance_tol)
    if rows is not None:
        keep = np.isin(qr, np.asarray(rows, np.int64))
        qr, qc = qr[keep], qc[keep]
    return QuerySide.build(qr, qc, feats, config)


def join_tree(feats: np.ndarray, config: CommonConfig):
    """The tree side of a join: a cKDTree over the first ``JOIN_DIMS`` scaled canonical
    features (None for an empty set)."""
    from scipy.spatial import cKDTree
    if len(feats) == 0:
        return None
    return cKDTree(feats[:, :JOIN_DIMS] / feature_scale(config)[:JOIN_DIMS])


def join_sets(query: FeasibleSet, tree_feats: np.ndarray, tree, config: CommonConfig,
              query_feats: np.ndarray | None = None, rows: np.ndarray | None = None,
              side: QuerySide | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (a, b): grasp a of ``query`` and tree grasp b within the tolerances of a.

    tree_feats: (B, 18) canonical features of the other set; tree: a cKDTree over the
    first ``tree.m`` features scaled by ``feature_scale(config)`` (:func:`join_tree`; None
    builds it). rows: only these query grasps (default all); side: a prebuilt
    :func:`query_side` (then rows is ignored). Query grasps are tried in each near-tie
    order; a pair is listed once. Returns two (K,) int arrays sorted by (a, b).

    Candidates come from a dual-tree range search (``sparse_distance_matrix``, Chebyshev
    radius 1: the tolerance box) over the six log-distances only, then the exact test on
    all 18 features (:func:`within_tolerance`, JOIN_BLOCK candidates at a time). A k-d
    tree prunes poorly in 18 dimensions: on 10^5 x 10^5 planned grasps (cylinder ->
    capsule) per-point queries in 18-D took 19.4 s, the dual-tree search 8.0 s in 18-D and
    3.5 s in 6-D, with the same pairs (benchmarks/common.py measures it again).
    """
    empty = np.zeros(0, np.int64), np.zeros(0, np.int64)
    if len(tree_feats) == 0:
        return empty
    scale = feature_scale(config)
    side = side if side is not None else query_side(query, config, rows)
    if len(side) == 0:
        return empty
    if tree is None:
        tree = join_tree(tree_feats, config)
    dims = int(tree.m)
    qtree = side.tree
    if qtree is None or int(qtree.m) != dims:
        from scipy.spatial import cKDTree
        qtree = cKDTree(side.features(dims=dims) / scale[:dims])
    m = qtree.sparse_distance_matrix(tree, 1.0 + 1e-9, p=np.inf, output_type="ndarray")
    if len(m) == 0:
        return empty
    qi, bi = m["i"].astype(np.intp), m["j"].astype(np.intp)  # copies: m can go
    del m
    ok = np.empty(len(qi), bool)
    for lo in range(0, len(qi), JOIN_BLOCK):
        hi = lo + JOIN_BLOCK
        ok[lo:hi] = within_tolerance(side.features(qi[lo:hi]), tree_feats[bi[lo:hi]], config)
    if not ok.any():
        return empty
    pair = np.unique(np.stack([side.rows[qi[ok]].astype(np.int64),
                               bi[ok].astype(np.int64)], axis=1), axis=0)
    return pair[:, 0], pair[:, 1]


# ---------------------------------------------------------------------------------------
# the cover
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CommonConfiguration:
    """One gripper configuration and the objects it grasps.

    anchor: (object index, grasp row) of the feasible grasp it was taken from.
    points, normals: (4, 3), the configuration in the gripper frame (the anchor's canonical
        frame: origin p0, x along p0p1, z normal to the face p0 p1 p2), m / unit.
    matches: object index -> grasp row of that object's best (highest-eps) feasible grasp
        within the tolerances, the anchor's own object included.
    eps: object index -> that grasp's eps_l1. min_eps: the ranking key.
    """

    anchor: tuple[int, int]
    points: np.ndarray
    normals: np.ndarray
    matches: dict[int, int]
    eps: dict[int, float]
    candidates: dict[int, int] = field(default_factory=dict)

    @property
    def covers(self) -> frozenset[int]:
        return frozenset(self.matches)

    @property
    def min_eps(self) -> float:
        return min(self.eps.values())


@dataclass(frozen=True)
class CommonResult:
    """Outcome of :func:`find_common`.

    common: configurations covering every object, best min-eps first (may be empty).
    cover: the fewest configurations that together cover every coverable object
        (one element when ``common`` is non-empty: its best).
    uncovered: objects with no feasible grasp at all.
    stats: counters (feasible sizes, pairs, grasps scored, times).
    eps: per object, (G,) eps_l1 of each grasp (NaN: never scored, it matched nothing).
    """

    names: tuple[str, ...]
    common: tuple[CommonConfiguration, ...]
    cover: tuple[CommonConfiguration, ...]
    uncovered: tuple[int, ...]
    stats: dict
    eps: tuple[np.ndarray, ...] = ()


def gripper_frame(points: np.ndarray) -> np.ndarray:
    """(4, 4) homogeneous transform gripper <- object frame of a canonically ordered grasp:
    origin p0, x along p0p1, z along (p1 - p0) x (p2 - p0)."""
    p0, p1, p2 = points[0], points[1], points[2]
    x = p1 - p0
    x = x / np.linalg.norm(x)
    z = np.cross(p1 - p0, p2 - p0)
    z = z / np.linalg.norm(z)
    y = np.cross(z, x)
    rot = np.stack([x, y, z])  # rows: gripper axes in the object frame
    t = np.eye(4)
    t[:3, :3] = rot
    t[:3, 3] = -rot @ p0
    return t


def find_common(sets: Sequence[FeasibleSet], config: CommonConfig,
                score: Callable[[int, np.ndarray], np.ndarray] | None = None,
                progress: Callable[[str], None] | None = None,
                all_levels: bool = False) -> CommonResult:
    """The common grasps of ``sets`` (seed 001's JoinFCGS + Classification).

    score(object index, rows) -> eps_l1 of those grasps, called only for grasps whose eps
    is NaN and that take part in a match (lazy: scoring every grasp of a 10^5 set costs
    minutes, the join seconds). Grasps with eps < q_min are not feasible and never match.
    Anchors are evaluated level by level (how many objects their raw matches reach,
    highest first) only while a level can still change the greedy cover; ``all_levels``
    evaluates every level (the same cover; stats "configurations" then counts them all).
    Raises NoCommonGraspError when no object has a feasible grasp.
    """
    import time

    t0 = time.perf_counter()
    say = progress or (lambda s: None)
    n_obj = len(sets)
    if n_obj < 2:
        raise ConfigError(f"objects: need at least 2 objects for a common grasp, got {n_obj}")
    eps = [np.array(s.eps, float) for s in sets]
    scored = [0] * n_obj

    def ensure(k: int, rows: np.ndarray) -> np.ndarray:
        rows = np.unique(np.asarray(rows, np.int64))
        todo = rows[np.isnan(eps[k][rows])]
        if len(todo):
            if score is None:
                raise ConfigError(f"object {sets[k].name!r}: grasps without eps and no score "
                                  "function to compute it")
            eps[k][todo] = np.asarray(score(k, todo), float)
            scored[k] += len(todo)
        return eps[k][rows] >= config.q_min

    feats, orders, trees, sides = [], [], [], []
    for s in sets:
        # in blocks, each grasp's areas and edges once; the near-tie orders once per object
        f, o, qr, qc = feature_pass(s.points, s.normals, config.distance_tol)
        feats.append(f)
        orders.append(o)
        trees.append(join_tree(f, config))
        sides.append(QuerySide.build(qr, qc, f, config))
        del qr, qc
    t_feat = time.perf_counter() - t0

    # Common first: each anchor object's grasps are joined with the other objects one
    # after another, keeping only the grasps matched so far, so the anchors whose matches
    # reach every object (level n: the common grasps) cost about n full joins instead of
    # n (n - 1). The pairs of those rows are exactly the full join's (a grasp's near-tie
    # orders and matches do not depend on the other rows). The full pairwise joins run
    # only when no common grasp is feasible (the cover needs the lower levels).
    matches: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
    level_n: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
    full_rows: list[np.ndarray] = []  # per object: the anchors reaching every object
    n_pairs = 0
    for a in range(n_obj):
        rows, part = None, {}
        for b in range(n_obj):
            if b == a:
                continue
            if trees[b] is None:
                rows = np.zeros(0, np.int64)
                break
            ia, ib = join_sets(sets[a], feats[b], trees[b], config,
                               side=sides[a] if rows is None else
                               sides[a].restrict(rows, config))
            if rows is None:
                matches[(a, b)] = (ia, ib)
                n_pairs += len(ia)
                say(f"join {sets[a].name} -> {sets[b].name}: {len(ia)} pairs")
            part[b] = (ia, ib)
            rows = np.unique(ia)
            if len(rows) == 0:
                break
        full_rows.append(rows)
        for b, (ia, ib) in part.items():
            keep = np.isin(ia, rows)
            level_n[(a, b)] = (ia[keep], ib[keep])
    say("common first: " + ", ".join(f"{s.name} {len(r)}" for s, r in zip(sets, full_rows,
                                                                         strict=True))
        + f" anchors match grasps of all {n_obj} objects within the tolerance (whether "
        f"they are feasible, eps_l1 >= q_min = {config.q_min:g}, is checked next)")

    def raw_of(pairs: dict) -> list[np.ndarray]:
        """Raw coverage (ignoring eps): which objects each grasp of each object matches."""
        out = []
        for a in range(n_obj):
            m = np.zeros((len(sets[a]), n_obj), bool)
            m[:, a] = True
            for b in range(n_obj):
                if (a, b) in pairs:
                    m[pairs[(a, b)][0], b] = True
            out.append(m)
        return out

    # Lazy feasibility, level by level (an anchor's level: how many objects its raw
    # matches reach): an anchor is useful only if it is feasible and its matches in each
    # object include a feasible grasp. Level n (common to all) is always evaluated; lower
    # levels only while they could still change the greedy cover (see below), so the
    # ~10^5 anchors that match one other object are not scored when a common grasp or a
    # cover from higher levels is already decided.
    configs: list[CommonConfiguration] = []
    levels = [lv for lv in range(n_obj, 1, -1)]
    pairs_of = level_n  # read by evaluate / _configuration at call time
    raw = raw_of(level_n)

    def evaluate(level: int) -> None:
        for a in range(n_obj):
            cand = np.flatnonzero(raw[a].sum(axis=1) == level)
            if len(cand) == 0:
                continue
            feasible = ensure(a, cand)
            cand = cand[feasible]
            for b in range(n_obj):
                if (a, b) not in pairs_of:
                    continue
                ia, ib = pairs_of[(a, b)]
                sel = np.isin(ia, cand)
                if sel.any():
                    ensure(b, ib[sel])
            for row in cand:
                c = _configuration(a, int(row))
                if c is not None:
                    configs.append(c)

    def _configuration(a: int, row: int) -> CommonConfiguration | None:
        mt, ep, nc = {a: row}, {a: float(eps[a][row])}, {a: 1}
        for b in range(n_obj):
            if (a, b) not in pairs_of:
                continue
            ia, ib = pairs_of[(a, b)]
            lo, hi = np.searchsorted(ia, [row, row + 1])
            bs = ib[lo:hi]
            if len(bs) == 0:
                continue
            eb = eps[b][bs]
            ok = eb >= config.q_min
            if not ok.any():
                continue
            best = int(bs[ok][np.argmax(eb[ok])])
            mt[b], ep[b], nc[b] = best, float(eps[b][best]), int(ok.sum())
        if len(mt) < 2:
            return None
        o = orders[a][row]
        pts, nrm = sets[a].points[row][o], sets[a].normals[row][o]
        t = gripper_frame(pts)
        return CommonConfiguration((a, row), pts @ t[:3, :3].T + t[:3, 3], nrm @ t[:3, :3].T,
                                   mt, ep, nc)

    evaluated = [levels.pop(0)]
    evaluate(evaluated[0])
    joins = "common first"
    everything = frozenset(range(n_obj))
    if all_levels or not any(c.covers == everything for c in configs):
        # No feasible common grasp: the remaining full joins, then the lower levels.
        joins = "all pairs"
        for a in range(n_obj):
            for b in range(n_obj):
                if a == b or trees[b] is None or (a, b) in matches:
                    continue
                ia, ib = join_sets(sets[a], feats[b], trees[b], config, side=sides[a])
                matches[(a, b)] = (ia, ib)
                n_pairs += len(ia)
                say(f"join {sets[a].name} -> {sets[b].name}: {len(ia)} pairs")
        pairs_of = matches
        raw = raw_of(matches)
        configs = []
        evaluate(evaluated[0])  # the same level-n configurations (eps already known)
    raw_levels = {lv: int(sum(int(np.sum(r.sum(axis=1) == lv)) for r in raw))
                  for lv in range(n_obj, 1, -1)} if joins == "all pairs" else \
        {n_obj: int(sum(len(r) for r in full_rows))}
    t_join = time.perf_counter() - t0 - t_feat  # joins and the scoring of level n
    t_cover = time.perf_counter()

    common = sorted((c for c in configs if c.covers == everything),
                    key=lambda c: (-c.min_eps, c.anchor))
    # Objects with any feasible grasp (singletons count: the per-object grasp covers it).
    best_single: dict[int, CommonConfiguration] = {}
    for k, s in enumerate(sets):
        if len(s) == 0:
            continue
        known = np.flatnonzero(~np.isnan(eps[k]) & (eps[k] >= config.q_min))
        # No feasible grasp known (it matched nothing): score the set in blocks until one
        # is found (the planner's sets are uniform random subsets, so any block is a
        # uniform sample; the whole set cost 1.5 ms a grasp, 150 s for 10^5).
        for lo in range(0, len(s) if len(known) == 0 else 0, SINGLE_BLOCK):
            ensure(k, np.arange(lo, min(lo + SINGLE_BLOCK, len(s))))
            known = np.flatnonzero(~np.isnan(eps[k]) & (eps[k] >= config.q_min))
            if len(known):
                break
        if len(known) == 0:
            continue
        row = int(known[np.argmax(eps[k][known])])
        o = orders[k][row]
        pts, nrm = s.points[row][o], s.normals[row][o]
        t = gripper_frame(pts)
        best_single[k] = CommonConfiguration((k, row), pts @ t[:3, :3].T + t[:3, 3],
                                             nrm @ t[:3, :3].T, {k: row},
                                             {k: float(eps[k][row])}, {k: 1})
    coverable = frozenset(best_single)
    if not coverable:
        raise NoCommonGraspError("no object has a feasible grasp (force closure with "
                                 f"eps_l1 >= q_min = {config.q_min:g}); lower q_min or "
                                 "plan more grasps")
    # Greedy cover, evaluating lower levels lazily: an anchor of level L not evaluated yet
    # gains at most min(L, objects left) and covers at most L objects in all, so it cannot
    # beat the best evaluated pick (gain g, total c; cover_key) when that bound is < g,
    # or == g with L < c. Otherwise level L is evaluated first: the result is the greedy
    # cover over every configuration.
    left = set(coverable)
    cover: list[CommonConfiguration] = []
    while left:
        while levels:
            pool = configs + list(best_single.values())
            g, c = cover_key(max(pool, key=lambda x: cover_key(x, left)), left)[:2]
            bound = min(levels[0], len(left))
            if not all_levels and (bound < g or (bound == g and levels[0] < c)):
                break
            evaluated.append(levels.pop(0))
            evaluate(evaluated[-1])
        pool = configs + list(best_single.values())
        best = max(pool, key=lambda x: cover_key(x, left))
        new = best.covers & left
        if not new:
            break
        cover.append(best)
        left -= new
    stats = {"feasible_" + s.name: int(np.sum(eps[k] >= config.q_min)) for k, s in
             enumerate(sets)}
    stats.update({"grasps_" + s.name: len(s) for s in sets})
    stats.update({"scored_" + s.name: scored[k] for k, s in enumerate(sets)})
    stats.update({f"anchors_level_{lv}": k for lv, k in raw_levels.items()})
    stats.update(pairs=n_pairs, configurations=len(configs), common=len(common),
                 levels_evaluated=";".join(map(str, evaluated)), joins=joins,
                 time_features_s=t_feat, time_join_s=t_join,
                 time_cover_s=time.perf_counter() - t_cover,
                 time_s=time.perf_counter() - t0)
    return CommonResult(tuple(s.name for s in sets), tuple(common[: config.max_configs]),
                        tuple(cover), tuple(sorted(everything - coverable)), stats,
                        tuple(eps))


def cover_key(c: CommonConfiguration, left) -> tuple:
    """The greedy cover's choice key of configuration ``c`` when ``left`` are uncovered:
    (objects newly covered, objects covered in all, min eps over the newly covered, then
    the lower anchor for determinism). Of two picks covering as many new objects the one
    that grasps more objects in all is the better gripper configuration."""
    new = c.covers & frozenset(left)
    return (len(new), len(c.covers), min((c.eps[k] for k in new), default=-1.0),
            -c.anchor[0], -c.anchor[1])


def greedy_cover(configs: Sequence[CommonConfiguration],
                 universe: frozenset[int]) -> list[CommonConfiguration]:
    """Greedy minimum set cover of ``universe`` by ``configs``' coverage.

    Each round takes the configuration with the largest :func:`cover_key` (most newly
    covered objects, then most covered in all, then the higher min-eps over the newly
    covered). Greedy is within ln(n) + 1 of the minimum (Chvatal 1979).
    """
    left = set(universe)
    out: list[CommonConfiguration] = []
    while left:
        best = max(configs, key=lambda c: cover_key(c, left))
        new = best.covers & left
        if not new:
            break
        out.append(best)
        left -= new
    return out
