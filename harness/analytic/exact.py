"""Ferrari-Canny epsilon with *circular* friction cones (no linearisation).

Contact i (point p_i, inward unit normal n_i, reference point c, torque scale rho) with
unit normal force applies wrenches ``w = (f, r_i x f / rho)``, ``r_i = p_i - c``, for f on
the disk ``n_i + mu t``, ``|t| <= 1``, ``t . n_i = 0``. For a unit direction u = (u_f, u_t)
of the rho-scaled wrench space, ``u . w = f . a_i(u)`` with ``a_i(u) = u_f + (u_t x r_i) /
rho`` (since ``u_t . (r x f) = f . (u_t x r)``), so the disk's support function is closed
form (ALGORITHMS.md)::

    h_i(u) = a_i . n_i + mu |a_i - (a_i . n_i) n_i|,   attained at f = n_i + mu t*,
    t* = the unit tangential part of a_i.

The L1 GWS is conv(U disks): ``h(u) = max_i h_i(u)``; the Linf GWS is the Minkowski sum of
conv({0} U disk_i): ``h(u) = sum_i max(0, h_i(u))``. eps = min over unit u of h(u) when the
origin is interior. L1: an active-set Newton method on the KKT system of that minimum
(:func:`eps_l1_newton`, from the inscribed polygon hull's candidate facets; each contact
touches the nearest face at one rim point, along its whole disk, or not at all), with the
cutting planes of :func:`harness.analytic.hull.inradius` (certified relative gap) wherever
it does not answer; Linf: the cutting planes. No polygon enters the value, so it does not
depend on how one is turned. docs/metrics.md has the method, its guards and checks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.analytic.hull import FC_TOL, inradius, push_out, qhull

EXACT_TOL = 1e-7  # certified relative gap between lower and upper bound (issue: 1e-6)


def disk_support(u: np.ndarray, r: np.ndarray, n_in: np.ndarray, mu: float,
                 rho: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-contact support values (k, 4) and support wrenches (k, 4, 6) for directions u (k, 6).

    r: (4, 3) contact points minus the reference point (m); n_in: (4, 3) inward unit normals.
    """
    a = u[:, None, :3] + np.cross(u[:, None, 3:], r[None]) / rho  # (k, 4, 3)
    an = np.einsum("kij,ij->ki", a, n_in)
    ap = a - an[..., None] * n_in
    apn = np.linalg.norm(ap, axis=-1)
    h = an + mu * apn
    t = ap / np.where(apn > 1e-300, apn, 1.0)[..., None]
    f = n_in + mu * t
    w = np.concatenate([f, np.cross(np.broadcast_to(r, f.shape), f) / rho], axis=-1)
    return h, w


def l1_support(r, n_in, mu, rho):
    """Support function of the circular-cone L1 GWS: h = max_i h_i, attained on the disk
    of the largest h_i (offering every disk's point instead grows the hulls faster than it
    closes the gap: measured 2x slower)."""

    def support(u):
        h, w = disk_support(u, r, n_in, mu, rho)
        i = np.argmax(h, axis=1)
        rows = np.arange(len(u))
        return h[rows, i], w[rows, i][:, None]

    return support


def linf_support(r, n_in, mu, rho):
    """Support function of the circular-cone Linf GWS: h = sum_i max(0, h_i)."""

    def support(u):
        h, w = disk_support(u, r, n_in, mu, rho)
        pos = h > 0
        return np.where(pos, h, 0.0).sum(axis=1), (w * pos[..., None]).sum(axis=1)[:, None]

    return support


def separated_by_facets(points: np.ndarray, normals: np.ndarray, com: np.ndarray,
                        rho: float, mu: float, hull, away: np.ndarray | None = None) -> bool:
    """True when a normal u of a facet of ``hull`` (an inscribed polygon's L1 hull that
    does not hold the origin; or None) with the origin on its outer side, or u = -away /
    |away| (``away``: a point with every inscribed wrench w . away > 0, the force-closure
    screen's certificate; zeros: none), has the circular-cone GWS's support h(u) < 0: the
    origin is then outside it too (eps = 0). points, normals (4, 3), outward normals."""
    u = []
    if hull is not None:
        eq = hull.equations
        u.append(eq[eq[:, -1] >= 0, :-1])  # facets with the origin on or beyond their outer side
    if away is not None and np.any(away):
        u.append(-np.asarray(away, float)[None] / np.linalg.norm(away))
    u = np.vstack(u) if u else np.zeros((0, 6))
    if not len(u):
        return False
    h, _ = disk_support(u, np.asarray(points, float) - np.asarray(com, float),
                        -np.asarray(normals, float), mu, rho)
    return bool((h.max(axis=1) < -1e-12).any())


def eps_exact_one(points: np.ndarray, normals: np.ndarray, com: np.ndarray, rho: float,
                  mu: float, start: np.ndarray, model: str = "l1", hull=None,
                  tol: float = EXACT_TOL) -> float:
    """eps of one grasp with circular cones; ``start`` (n, 6): wrenches inside the GWS
    (e.g. an inscribed polygon's), ``hull`` their ready hull if any.

    L1: :func:`eps_l1_exact_batch` of this grasp alone (the same float as in any batch);
    Linf: the cutting planes of :func:`eps_exact_certified`."""
    if model == "l1":
        return float(eps_l1_exact_batch(np.asarray(points, float)[None],
                                        np.asarray(normals, float)[None], com, rho, mu,
                                        [start], [hull], tol)[0])
    return eps_exact_certified(points, normals, com, rho, mu, start, model, hull, tol)


def eps_l1_exact_batch(points: np.ndarray, normals: np.ndarray, com: np.ndarray, rho: float,
                       mu: float, starts, hulls=None, tol: float = EXACT_TOL) -> np.ndarray:
    """(G,) circular-cone eps_l1 of G grasps on one object: points, normals (G, 4, 3)
    (outward normals), ``starts`` per grasp (n, 6) wrenches inside its GWS and ``hulls``
    their ready hulls (or None). :func:`eps_l1_newton_batch` (active-set Newton, all the
    grasps' starts in lock step: 2.8x faster than one grasp at a time on 120 benchmark FC
    grasps, 17x than the cutting planes, 2026-12-21; docs/metrics.md), with the certified cutting
    planes of :func:`eps_exact_certified` for each grasp it does not answer. A grasp's
    value does not depend on the others in the call."""
    points, normals = np.asarray(points, float), np.asarray(normals, float)
    com = np.asarray(com, float)
    hulls = [None] * len(points) if hulls is None else list(hulls)
    fast = eps_l1_newton_batch(points - com, -normals, mu, rho, starts, hulls)
    out = np.empty(len(points))
    for j, e in enumerate(fast):
        out[j] = e if e is not None else eps_exact_certified(
            points[j], normals[j], com, rho, mu, starts[j], "l1", hulls[j], tol)
    return out


def eps_exact_certified(points: np.ndarray, normals: np.ndarray, com: np.ndarray, rho: float,
                        mu: float, start: np.ndarray, model: str = "l1", hull=None,
                        tol: float = EXACT_TOL) -> float:
    """:func:`eps_exact_one` by cutting planes only (:func:`harness.analytic.hull.inradius`):
    a lower bound within ``tol`` (relative) of eps, certified by the inner hull."""
    r = np.asarray(points, float) - np.asarray(com, float)
    n_in = -np.asarray(normals, float)
    sup = l1_support(r, n_in, mu, rho) if model == "l1" else linf_support(r, n_in, mu, rho)
    return inradius(start, sup, tol, hull=hull)


# ---- the fast path: active-set Newton on the KKT system ---------------------------------
NEWTON_ITERS = 12  # Newton steps per start (converging ones take 4-8; see docs/metrics.md)
MAX_ITERS = 40  # ... and for the starts still below the best converged value
KKT_TOL = 1e-12  # converged: KKT residual (wrench units ~1) below this
SIGN_TOL = 1e-9  # ... and multipliers >= -SIGN_TOL, inactive contacts <= t + SIGN_TOL: a
# contact that touches with lam ~ 0 otherwise cycles in and out (h(u) is evaluated in
# full, so the value stays an upper bound; the first-order loss is ~SIGN_TOL)
SETTLE_TOL = 1e-8  # KKT residual below which the touching face may change
SETTLE_STEPS = 6  # ... or after this many steps without reaching it
WANDER = 1.5  # a start with max h above this times the best end so far is dropped
MAX_STEP = 0.5  # largest step of u per Newton iteration (unit sphere): damps far starts
KINK = 1e-9  # |B_i^T u| at or below this: the whole disk i touches (FLAT)
INACTIVE, CURVED, FLAT = 0, 1, 2  # a contact's part in the touching face: none, one point, all


@dataclass(frozen=True)
class Disks:
    """The k disks of unit-normal-force wrenches of G grasps, as ``C_i + mu B_i tau``,
    |tau| <= 1: ``C`` (G, k, 6) = W_i n_i and ``B`` (G, k, 6, 2) = W_i [t1, t2] with ``W_i f
    = (f, r_i x f / rho)``, so ``h_i(u) = C_i . u + mu |B_i^T u|`` (B_i^T u: a_i's
    tangential coordinates); ``mu`` (G,). Every product is row by row (einsum over one
    grasp's own rows, no matrix product across grasps), so a grasp's values are the same
    floats alone or among any others (tests/test_metrics_exact.py)."""

    C: np.ndarray
    B: np.ndarray
    mu: np.ndarray

    @classmethod
    def of(cls, r: np.ndarray, n_in: np.ndarray, mu, rho) -> Disks:
        """From contact points minus the reference point r (k, 3) or (G, k, 3) (m), inward
        unit normals n_in (same shape), mu and the torque scale rho (m), each a number or
        (G,). Any orthonormal tangents: h does not depend on the choice (crosses written
        out: numpy's cross costs 0.1 ms a call)."""
        r, n_in = np.asarray(r, float), np.asarray(n_in, float)
        if r.ndim == 2:
            r, n_in = r[None], n_in[None]
        g = len(r)
        rho = np.broadcast_to(np.asarray(rho, float), (g,))
        n = n_in / np.linalg.norm(n_in, axis=-1, keepdims=True)
        # t1: the world axis least aligned with n, made orthogonal to it
        e = np.eye(3)[np.argmin(np.abs(n), axis=-1)]
        t1 = e - np.einsum("gij,gij->gi", e, n)[..., None] * n
        t1 /= np.linalg.norm(t1, axis=-1, keepdims=True)
        t2 = _cross(n, t1)
        f = np.stack([n, t1, t2], axis=2)  # (G, k, 3, 3): forces n, t1, t2
        w = np.concatenate([f, _cross(np.broadcast_to(r[:, :, None], f.shape), f)
                            / rho[:, None, None, None]], axis=-1)
        return cls(np.ascontiguousarray(w[:, :, 0]), np.ascontiguousarray(
            np.swapaxes(w[:, :, 1:], 2, 3)), np.broadcast_to(np.asarray(mu, float), (g,)).copy())

    def take(self, g: int) -> Disks:
        """Grasp g alone."""
        return Disks(self.C[g:g + 1], self.B[g:g + 1], self.mu[g:g + 1])

    def terms(self, u: np.ndarray, gi: np.ndarray | None = None):
        """For directions u (q, 6) of grasps gi (q,) (default: grasp 0): :func:`_terms`."""
        gi = np.zeros(len(u), int) if gi is None else gi
        return _terms(u, self.C[gi], self.B[gi], self.mu[gi])

    def h_of(self, g: int, u: np.ndarray) -> np.ndarray:
        """(q, k) support values of grasp g alone for directions u (q, 6): one matrix
        product (5x faster than :meth:`h` on a hull's ~1,000 facet normals)."""
        k = self.C.shape[1]
        al = (u @ self.B[g].transpose(1, 0, 2).reshape(6, 2 * k)).reshape(len(u), k, 2)
        return u @ self.C[g].T + self.mu[g] * np.sqrt(np.einsum("qij,qij->qi", al, al))

    def h(self, u: np.ndarray, gi: np.ndarray | None = None) -> np.ndarray:
        """(q, k) per-contact support values for directions u (q, 6) of grasps gi."""
        gi = np.zeros(len(u), int) if gi is None else gi
        al = np.einsum("qa,qkaj->qkj", u, self.B[gi])
        return (np.einsum("qa,qka->qk", u, self.C[gi])
                + self.mu[gi, None] * np.sqrt(np.einsum("qij,qij->qi", al, al)))


def _terms(u, C, B, mu):
    """For directions u (q, 6) and each row's disks C (q, k, 6), B (q, k, 6, 2), mu (q,):
    h (q, k), support points p (q, k, 6), curvature directions g (q, k, 6), |B^T u| (q, k;
    1 where 0) and B^T u (q, k, 2). The Hessian of h_i is ``mu / |B_i^T u| g_i g_i^T``
    (rank one: the disk's rim curvature)."""
    al = np.einsum("qa,qkaj->qkj", u, B)
    na = np.sqrt(np.einsum("qij,qij->qi", al, al))
    safe = np.where(na > 1e-300, na, 1.0)
    ah = al / safe[..., None]
    m = mu[:, None]
    h = np.einsum("qa,qka->qk", u, C) + m * na
    p = C + m[..., None] * np.einsum("qkaj,qkj->qka", B, ah)
    g = np.einsum("qkaj,qkj->qka", B, ah[..., ::-1] * np.array([-1.0, 1.0]))
    return h, p, g, safe, al


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (3)."""
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def _residual(C, B, u, t, nu, md, la, be, terms):
    """KKT residual (q, 8 + 3k) of :func:`newton_l1`'s system at the given state (each
    row's disks C, B as in :func:`_terms`)."""
    h, p, g, na, al = terms
    cur, flat, off = md == CURVED, md == FLAT, md == INACTIVE
    lc = np.where(off, 0.0, la)
    k = C.shape[1]
    r0 = 8 + 3 * np.arange(k)
    R = np.empty((len(u), 8 + 3 * k))
    R[:, :6] = (np.einsum("qi,qia->qa", np.where(cur, lc, 0.0), p)
                + np.einsum("qi,qia->qa", np.where(flat, lc, 0.0), C)
                + np.einsum("qij,qiaj->qa", np.where(flat[..., None], be, 0.0), B)
                - nu[:, None] * u)
    R[:, 6] = lc.sum(axis=1) - 1.0
    R[:, 7] = 0.5 * (np.einsum("qa,qa->q", u, u) - 1.0)
    R[:, r0] = np.where(off, la, np.where(flat, np.einsum("qa,qia->qi", u, C), h) - t[:, None])
    R[:, r0[:, None] + [1, 2]] = np.where(flat[..., None], al, be)
    return R


def _solve(J: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Newton steps -J^-1 R, matrix by matrix: LU where J is regular, least squares where
    LU meets an exact zero pivot (a singular face), so one matrix's step never depends on
    the others in the stack."""
    try:
        return np.linalg.solve(J, -R[..., None])[..., 0]
    except np.linalg.LinAlgError:
        pass
    bad = np.linalg.slogdet(J)[0] == 0  # the same LU (getrf) as solve's
    dz = np.empty(R.shape)
    if (~bad).any():
        dz[~bad] = np.linalg.solve(J[~bad], -R[~bad, :, None])[..., 0]
    for j in np.flatnonzero(bad):
        dz[j] = np.linalg.lstsq(J[j], -R[j], rcond=None)[0]
    return dz


def newton_l1(D: Disks, u: np.ndarray, mode: np.ndarray, lam: np.ndarray,
              beta: np.ndarray, gi: np.ndarray | None = None):
    """Local minima of ``h(u) = max_i h_i(u)`` on the unit sphere, from q starts at once,
    start j of grasp ``gi[j]`` of D (default: all of grasp 0).

    KKT of min t s.t. h_i(u) <= t, |u| = 1: ``sum_i lam_i s_i = nu u`` with s_i in the
    subdifferential of h_i, ``h_i(u) = t`` where lam_i > 0, ``sum lam_i = 1``, |u| = 1 (then
    nu = t and the touching point t u lies in the convex hull of the disks' touching
    parts). A contact's part (``mode``) is INACTIVE (lam_i = 0), CURVED (B_i^T u != 0:
    h_i smooth, s_i = p_i(u) its one support point) or FLAT (B_i^T u = 0: the whole disk
    touches, h_i has a cone kink there and s_i = C_i + B_i beta_i / lam_i is any disk
    point, ``|beta_i| <= mu lam_i``; three vertices of a polygon on a facet make it so).
    Newton on z = (u, t, nu, (lam_i, beta_i)_i), 8 + 3k unknowns, exact Hessian. Once the
    current face is (nearly) solved, a negative lam makes its contact INACTIVE, a FLAT
    contact whose beta leaves the disk turns CURVED, a CURVED one reaching its kink turns
    FLAT and an inactive one above t enters (changing it at every step makes a small
    multiplier cycle in and out: measured, most starts then never converge).

    u (q, 6) start directions, mode (q, k), lam (q, k), beta (q, k, 2) start states.
    Returns (eps (q,): h at the converged unit u, +inf where not converged; u (q, 6);
    mode; lam; low (G,): per grasp the lowest h(u) of a start given up on, +inf if none).
    A start is given up when its h exceeds WANDER times its grasp's best converged value
    (after 3 steps), or is not below it after NEWTON_ITERS steps, or after MAX_ITERS.
    Every finite value is an upper bound of eps (h(u) >= eps for every unit u), and eps
    itself where the start lay in the global minimum's basin. All starts step in lock
    step, every quantity row by row or per grasp, so a grasp's values do not depend on
    the other grasps in the call.
    """
    q, k = mode.shape
    gi = np.zeros(q, int) if gi is None else np.asarray(gi, int)
    n = 8 + 3 * k
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    mode, lam, beta = mode.copy(), lam.copy(), beta.copy()
    t = np.where(mode > 0, D.h(u, gi), -np.inf).max(axis=1)
    nu = t.copy()
    ok = np.zeros(q, bool)
    since = np.zeros(q, int)  # steps since the touching face last changed
    live = np.arange(q)
    i6, r0 = np.arange(6), 8 + 3 * np.arange(k)
    # per grasp: the lowest converged value; the lowest h where a start was dropped
    best, low = np.full(len(D.C), np.inf), np.full(len(D.C), np.inf)
    for step in range(MAX_ITERS):
        uu, tt, nn = u[live], t[live], nu[live]
        md, la, be = mode[live], lam[live], beta[live]
        gl = gi[live]
        Cq, Bq, mq = D.C[gl], D.B[gl], D.mu[gl]
        terms = _terms(uu, Cq, Bq, mq)
        h, _, _, na, al = terms
        R = _residual(Cq, Bq, uu, tt, nn, md, la, be, terms)
        off = md == INACTIVE
        over = np.where(off, h - tt[:, None], -np.inf)
        neg = np.where(off, np.inf, la)
        nb = np.sqrt(np.einsum("qij,qij->qi", be, be))
        outside = (md == FLAT) & (nb > mq[:, None] * la * (1 + 1e-9) + KKT_TOL)
        kink = (md == CURVED) & (na <= KINK)
        res = np.abs(R).max(axis=1)
        conv = ((res <= KKT_TOL) & (over.max(axis=1) <= SIGN_TOL)
                & (neg.min(axis=1) >= -SIGN_TOL) & ~outside.any(axis=1) & ~kink.any(axis=1))
        ok[live[conv]] = True
        hm = h.max(axis=1)
        if conv.any():
            np.minimum.at(best, gl[conv], hm[conv])
        bl = best[gl]
        # a start whose h is far above its grasp's best end so far after a few steps is
        # wandering (a facet far from the touching face): measured, those never converge
        lost = (step >= 3) & (hm > WANDER * bl) & ~conv
        # past NEWTON_ITERS only the starts still below the best end go on (a singular
        # face converges linearly: two mirror contacts, measured ~30 steps)
        lost |= (step >= NEWTON_ITERS) & (hm >= bl) & ~conv
        if step == MAX_ITERS - 1:
            lost |= ~conv
        if lost.any():
            np.minimum.at(low, gl[lost], hm[lost])
        settle = ((res <= SETTLE_TOL) | (since[live] >= SETTLE_STEPS)) & ~conv
        changed = np.zeros(len(live), bool)
        if settle.any() or kink.any():
            drop = (neg.min(axis=1) < -KKT_TOL) & ((md > 0).sum(axis=1) > 1) & settle
            j = np.argmin(neg, axis=1)
            md[drop, j[drop]] = INACTIVE
            la[drop, j[drop]] = 0.0
            be[drop, j[drop]] = 0.0
            swap = outside & (settle & ~drop)[:, None]
            if swap.any():  # beta past the rim: one curved support point in its direction
                qi, ci = np.nonzero(swap)
                uu[qi] += 1e-6 * np.einsum("qaj,qj->qa", Bq[qi, ci],
                                           be[qi, ci] / nb[qi, ci, None])
                md[qi, ci] = CURVED
                be[qi, ci] = 0.0
            fold = kink & ~(drop[:, None] | swap)  # at the kink: the whole disk touches
            md[fold] = FLAT
            be[fold] = (mq[:, None] * la)[fold, None] * al[fold] / na[fold, None]
            add = (over.max(axis=1) > KKT_TOL) & settle & ~drop & ~swap.any(axis=1)
            j = np.argmax(over, axis=1)
            md[add, j[add]] = np.where(na[add, j[add]] <= KINK, FLAT, CURVED)
            changed = drop | swap.any(axis=1) | fold.any(axis=1) | add
            mode[live], lam[live], beta[live] = md, la, be
        since[live] = np.where(changed, 0, since[live] + 1)
        keep = ~(conv | lost)
        live = live[keep]
        if not len(live):
            break
        uu, tt, nn, md, la, be = uu[keep], tt[keep], nn[keep], md[keep], la[keep], be[keep]
        Cq, Bq, mq = Cq[keep], Bq[keep], mq[keep]
        terms = tuple(x[keep] for x in terms)
        R = R[keep]
        ch = changed[keep]
        if ch.any():  # the state moved there: its terms and residual again
            uu[ch] /= np.linalg.norm(uu[ch], axis=1, keepdims=True)
            sub = _terms(uu[ch], Cq[ch], Bq[ch], mq[ch])
            for x, y in zip(terms, sub, strict=True):
                x[ch] = y
            R[ch] = _residual(Cq[ch], Bq[ch], uu[ch], tt[ch], nn[ch], md[ch], la[ch], be[ch],
                              sub)
        _, p, g, na, _ = terms
        cur, flat, off = md == CURVED, md == FLAT, md == INACTIVE
        lc = np.where(off, 0.0, la)
        m = len(live)
        J = np.zeros((m, n, n))
        J[:, :6, :6] = np.einsum("qia,qib->qab", np.where(cur, mq[:, None] * lc / na, 0.0)
                                 [..., None] * g, g)
        J[:, i6, i6] -= nn[:, None]
        J[:, :6, 7] = -uu
        grad = np.where(cur[..., None], p, 0.0) + np.where(flat[..., None], Cq, 0.0)
        J[:, :6, r0] = np.swapaxes(grad, 1, 2)  # column lam_i: p_i (curved), C_i (flat)
        fb = np.where(flat[..., None, None], np.swapaxes(Bq, 2, 3), 0.0)  # (m, k, 2, 6)
        J[:, :6, r0 + 1] = np.swapaxes(fb[:, :, 0], 1, 2)  # columns beta_i: B_i (flat)
        J[:, :6, r0 + 2] = np.swapaxes(fb[:, :, 1], 1, 2)
        J[:, 6, r0] = ~off
        J[:, 7, :6] = uu
        J[:, r0, :6] = grad  # row i: h_i - t, or lam_i = 0 (inactive)
        J[:, r0, 6] = -1.0 * ~off
        J[:, r0, r0] = off
        J[:, r0 + 1, :6] = fb[:, :, 0]  # rows beta_i: B_i^T u = 0 (flat), or beta_i = 0
        J[:, r0 + 2, :6] = fb[:, :, 1]
        J[:, r0 + 1, r0 + 1] = ~flat
        J[:, r0 + 2, r0 + 2] = ~flat
        dz = _solve(J, R)
        du = np.linalg.norm(dz[:, :6], axis=1)
        dz *= np.minimum(1.0, MAX_STEP / np.maximum(du, 1e-300))[:, None]
        un = uu + dz[:, :6]
        u[live] = un / np.linalg.norm(un, axis=1, keepdims=True)
        t[live] = tt + dz[:, 6]
        nu[live] = nn + dz[:, 7]
        lam[live] = np.where(off, 0.0, la + dz[:, r0])
        beta[live] = np.where(flat[..., None], be + dz[:, r0[:, None] + [1, 2]], 0.0)
    eps = np.full(q, np.inf)
    if ok.any():
        eps[ok] = D.h(u[ok], gi[ok]).max(axis=1)
    return eps, u, mode, lam, low


def is_saddle(D: Disks, u: np.ndarray, mode: np.ndarray, lam: np.ndarray, t: float,
              g: int = 0) -> bool:
    """Whether the KKT point (u, mode, lam, value t) of :func:`newton_l1` for grasp g of D
    is a saddle: on the directions d that keep every touching part touching to first order
    (p_i . d = 0 for curved contacts with lam_i > 0, C_i . d = 0 and B_i^T d = 0 for flat
    ones, u . d = 0), h changes by ``d^T (sum lam_i H_i - t I) d / 2``; a negative value
    there, along a direction (either sign) that raises no other contact at t to first
    order, is a saddle of the max (Newton on the KKT system converges to those as readily
    as to minima). A contact at t with lam_i ~ 0 (mirror-symmetric grasps) only blocks the
    directions that raise it."""
    h, p, gd, na, _ = D.terms(u[None], np.array([g]))
    h, p, gd, na = h[0], p[0], gd[0], na[0]
    C, B, mu = D.C[g], D.B[g], D.mu[g]
    cur, flat = mode == CURVED, mode == FLAT
    strong = cur & (lam > SIGN_TOL)
    A = np.vstack([u[None], p[strong], C[flat]] + [B[i].T for i in np.flatnonzero(flat)])
    _, sv, vt = np.linalg.svd(A)
    N = vt[int((sv > 1e-9 * sv[0]).sum()):].T  # (6, free) directions along the face
    if N.shape[1] == 0:
        return False
    H = np.einsum("i,ia,ib->ab", np.where(cur, mu * lam / na, 0.0), gd, gd) - t * np.eye(6)
    ev, vec = np.linalg.eigh(N.T @ H @ N)
    weak = ~strong & ~flat & (h >= t - SIGN_TOL * max(1.0, abs(t)))
    for j in np.flatnonzero(ev < -1e-9 * max(1.0, abs(t))):
        d = N @ vec[:, j]
        rise = p[weak] @ d
        if (rise <= 1e-9).all() or (rise >= -1e-9).all():
            return True
    return False


def start_contacts(start: np.ndarray, C: np.ndarray, B: np.ndarray) -> np.ndarray:
    """(n,) the contact whose disk plane (centre C (k, 6), directions B (k, 6, 2): one
    grasp's) each start point lies on (to 1e-9 of the scale), -1 for none (then it seeds
    no active set). The polygons' layout (contact-major, equal counts:
    harness.analytic.wrench) is tried first, every contact where it does not fit."""
    Q = np.linalg.qr(B)[0]  # (k, 6, 2) orthonormal basis of each disk's plane
    n, k = len(start), len(C)
    tol = 1e-9 * max(1.0, float(np.abs(start).max()))
    if n % k == 0:
        i = np.repeat(np.arange(k), n // k)
        d = start - C[i]
        res = d - np.einsum("naj,nj->na", Q[i], np.einsum("naj,na->nj", Q[i], d))
        if (np.einsum("na,na->n", res, res) <= tol * tol).all():
            return i
    d = start[:, None, :] - C[None]  # (n, k, 6)
    off = d - np.einsum("kaj,nkj->nka", Q, np.einsum("kaj,nka->nkj", Q, d))
    res = np.linalg.norm(off, axis=-1)
    i = np.argmin(res, axis=1)
    return np.where(res[np.arange(n), i] <= tol, i, -1)


def _one_per_hyperplane(eq, cand, simp, v, bary, cid, k):
    """The candidate facets ``cand`` (hull.equations rows ``eq``; their simplices, vertex
    wrenches, barycentric weights of the nearest point and vertex contacts) one per
    distinct hyperplane (to 1e-9) and number of vertices per contact: its first simplex
    that holds the nearest point, else its first."""
    cnt = (cid[:, :, None] == np.arange(k)).sum(axis=1)
    key = np.concatenate([np.round(eq[cand] * 1e9).astype(np.int64), cnt], axis=1)
    _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    held = np.full(len(first), len(cand))
    np.minimum.at(held, inv.reshape(-1), np.where((bary >= -1e-12).all(axis=1),
                                                  np.arange(len(cand)), len(cand)))
    pick = np.sort(np.where(held < len(cand), held, first))
    return cand[pick], simp[pick], v[pick], bary[pick], cid[pick]


def _newton_starts(D: Disks, g: int, start: np.ndarray, hull, dedupe: bool = True):
    """Grasp g's starts for :func:`newton_l1`: (u, mode, lam, beta, upper), or a float
    (the answer without Newton: 0.0), "outside" (the origin is not inside conv(start)) or
    None (no hull). See :func:`eps_l1_newton_batch`."""
    if hull is None:
        hull = qhull(start)
    if hull is None:
        return None
    eq = hull.equations
    off, nrm = -eq[:, -1], eq[:, :6]
    C, B = D.C[g], D.B[g]
    k = len(C)
    upper = float(D.h_of(g, nrm).max(axis=1).min())
    if upper <= FC_TOL:
        return 0.0  # a direction in which the body does not reach past the origin
    if not off.min() > FC_TOL:
        return "outside"  # the origin is not inside conv(start): the ray argument fails
    cand = np.flatnonzero(off <= upper * (1 + 1e-9))
    simp = hull.simplices[cand]
    v = start[simp]  # (q, 6, 6)
    try:  # barycentric weights of the facet's point nearest the origin (off * normal)
        bary = np.linalg.solve(np.swapaxes(v, 1, 2), (off[cand, None] * nrm[cand])[..., None])
        bary = bary[..., 0]
    except np.linalg.LinAlgError:
        bary = np.full(simp.shape, 1.0 / simp.shape[1])
    # qhull splits a face holding more than six points (a whole polygon and more) into
    # simplices of one hyperplane: with ``dedupe``, one start per hyperplane (3,207 ->
    # 1,205 starts on 120 benchmark FC grasps, docs/metrics.md)
    cid = start_contacts(start, C, B)[simp]
    if dedupe:
        cand, simp, v, bary, cid = _one_per_hyperplane(eq, cand, simp, v, bary, cid, len(C))
    q = len(cand)
    lam = np.zeros((q, k))
    cnt = np.zeros((q, k), int)
    dsum = np.zeros((q, k, 6))  # sum of bary (w_v - C_i) over contact i's vertices
    for j in range(simp.shape[1]):
        ok = cid[:, j] >= 0
        c = cid[ok, j]
        lam[ok, c] += bary[ok, j]
        cnt[ok, c] += 1
        dsum[ok, c] += bary[ok, j, None] * (v[ok, j] - C[c])
    # three vertices of one polygon span its plane: the facet holds that whole disk's plane
    mode = np.where(cnt >= 3, FLAT, np.where(cnt > 0, CURVED, INACTIVE))
    beta = np.einsum("kja,qka->qkj", np.linalg.pinv(B), dsum) * (mode == FLAT)[..., None]
    return nrm[cand], mode, lam, beta, upper


def eps_l1_newton_batch(r: np.ndarray, n_in: np.ndarray, mu, rho, starts, hulls=None
                        ) -> list[float | None]:
    """eps of the circular-cone L1 GWS of G grasps by :func:`newton_l1`, all their starts
    in lock step; per grasp a float, or None where this path does not answer (the caller
    then runs the certified cutting planes).

    r: (G, k, 3) contact points minus the reference point (m); n_in: (G, k, 3) inward unit
    normals; mu, rho: numbers or (G,); ``starts``: per grasp (n, 6) points of the body (the
    inscribed polygons' wrenches) and ``hulls`` their ready hulls (None: built here).

    With the origin inside conv(start): starts from every facet of conv(start) with offset
    <= the smallest support value over all facet normals (the ray from the origin to the
    nearest boundary point x* = eps u* leaves conv(start), which lies inside the body,
    through a facet of offset <= eps), one per hyperplane and face (qhull splits a face of
    more than six points into simplices of one hyperplane), each with the face its
    vertices give (a contact with three vertices on the facet FLAT, with one or two CURVED)
    and multipliers from the facet point nearest the origin. The answer: the lowest
    converged non-saddle value; refused when no start converged, when it exceeds a facet
    normal's support value (the minimum was missed) or a start given up on was lower. A
    refused grasp runs again from every candidate facet.

    With the origin outside conv(start) (a grasp FC at most with circular cones), the
    cutting planes' first phase (:func:`harness.analytic.hull.push_out`) pushes the
    facets that separate it out by support points until either a direction with h <=
    FC_TOL proves "not FC" (0.0) or the grown hull holds the origin (the grasp is FC) and
    goes on from there as above; None if neither within its rounds.

    A grasp's answer does not depend on the others in the call (test). Agreement with the
    certified value: tests and docs/metrics.md.
    """
    r, n_in = np.asarray(r, float), np.asarray(n_in, float)
    D = Disks.of(r, n_in, mu, rho)
    g = len(D.C)
    rho = np.broadcast_to(np.asarray(rho, float), (g,))
    hulls = [None] * g if hulls is None else list(hulls)
    starts = [np.asarray(s, float) for s in starts]
    out: list[float | None] = [None] * g
    # rounds: (grasp, dedupe) for each grasp still open; a refused grasp goes once more
    # from every candidate facet (1 of 300 benchmark FC grasps)
    todo = [(j, True) for j in range(g)]
    for _ in range(2):
        parts, gis, meta = [], [], {}
        for j, dedupe in todo:
            s = _newton_starts(D, j, starts[j], hulls[j], dedupe)
            if isinstance(s, str):  # grown until it holds the origin, then from there
                state, grown = push_out(starts[j], l1_support(r[j], n_in[j], D.mu[j],
                                                              rho[j]), hull=hulls[j])
                s = 0.0 if state == "outside" else None
                if state == "inside":
                    starts[j], hulls[j] = grown, qhull(grown)
                    s = _newton_starts(D, j, starts[j], hulls[j], dedupe)
                    s = None if isinstance(s, str) else s
            if s is None or isinstance(s, float):
                out[j] = s
                continue
            parts.append(s[:4])
            gis.append(np.full(len(s[0]), j))
            meta[j] = (s[4], dedupe)
        if not parts:
            break
        u0, mode, lam, beta = (np.concatenate(x) for x in zip(*parts, strict=True))
        gi = np.concatenate(gis)
        eps, u, md, la, low = newton_l1(D, u0, mode, lam, beta, gi)
        todo = []
        for j, (up, dedupe) in meta.items():
            rows = np.flatnonzero(gi == j)
            best = _lowest_minimum(D, j, rows[np.isfinite(eps[rows])], eps, u, md, la)
            if np.isfinite(best) and best <= up * (1 + 1e-12) and low[j] >= best * (1 - 1e-9):
                out[j] = best
            elif dedupe:
                todo.append((j, False))
        if not todo:
            break
    return out


def _lowest_minimum(D: Disks, g: int, rows, eps, u, md, la) -> float:
    """The lowest converged value among ``rows`` (grasp g's) that is not a saddle, +inf
    if none: one saddle check per distinct value, lowest first."""
    last = np.nan
    for i in rows[np.argsort(eps[rows], kind="stable")]:
        if abs(eps[i] - last) <= 1e-12 * last:
            continue
        last = eps[i]
        if not is_saddle(D, u[i], md[i], la[i], eps[i], g):
            return float(eps[i])
    return np.inf


def eps_l1_newton(r: np.ndarray, n_in: np.ndarray, mu: float, rho: float, start: np.ndarray,
                  hull=None) -> float | None:
    """:func:`eps_l1_newton_batch` for one grasp: r, n_in (k, 3), start (n, 6)."""
    return eps_l1_newton_batch(np.asarray(r, float)[None], np.asarray(n_in, float)[None],
                               mu, rho, [start], [hull])[0]
