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

from harness.analytic.hull import FC_TOL, inradius, qhull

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
                        rho: float, mu: float, hull) -> bool:
    """True when a facet of ``hull`` (an inscribed polygon's L1 hull that does not hold
    the origin) has a normal u in which the circular-cone GWS's support h(u) < 0: the
    origin is then outside it too (eps = 0). points, normals (4, 3), outward normals."""
    eq = hull.equations
    u = eq[eq[:, -1] >= 0, :-1]  # facets with the origin on or beyond their outer side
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

    L1: :func:`eps_l1_newton` (a KKT point of min h on the unit sphere; 4.4x faster in CPU
    time on 150 benchmark FC grasps, docs/metrics.md), with the certified cutting planes
    of :func:`eps_exact_certified` wherever it does not answer; Linf: the cutting planes."""
    r = np.asarray(points, float) - np.asarray(com, float)
    n_in = -np.asarray(normals, float)
    if model == "l1":
        e = eps_l1_newton(r, n_in, mu, rho, start, hull)
        if e is not None:
            return e
    return eps_exact_certified(points, normals, com, rho, mu, start, model, hull, tol)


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
    """The k disks of unit-normal-force wrenches of one grasp, as ``C_i + mu B_i tau``,
    |tau| <= 1: ``C`` (k, 6) = W_i n_i and ``B`` (k, 6, 2) = W_i [t1, t2] with ``W_i f =
    (f, r_i x f / rho)``, so ``h_i(u) = C_i . u + mu |B_i^T u|`` (B_i^T u: a_i's
    tangential coordinates). ``Bm`` (6, 2k) and ``Bb`` (2k, 6k, block diagonal) hold B
    for the two products every Newton step makes."""

    C: np.ndarray
    B: np.ndarray
    Bm: np.ndarray
    Bb: np.ndarray
    mu: float

    @classmethod
    def of(cls, r: np.ndarray, n_in: np.ndarray, mu: float, rho: float) -> Disks:
        """From contact points minus the reference point r (k, 3) (m), inward unit normals
        n_in (k, 3) and the torque scale rho (m). Any orthonormal tangents: h does not
        depend on the choice (crosses written out: numpy's cross costs 0.1 ms a call)."""
        n = n_in / np.linalg.norm(n_in, axis=1, keepdims=True)
        # t1: the world axis least aligned with n, made orthogonal to it
        e = np.eye(3)[np.argmin(np.abs(n), axis=1)]
        t1 = e - np.einsum("ij,ij->i", e, n)[:, None] * n
        t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
        t2 = _cross(n, t1)
        f = np.stack([n, t1, t2], axis=1)  # (k, 3, 3): forces n, t1, t2
        w = np.concatenate([f, _cross(np.broadcast_to(r[:, None], f.shape), f) / rho], axis=-1)
        C, B = w[:, 0], np.swapaxes(w[:, 1:], 1, 2)
        k = len(C)
        Bb = np.zeros((2 * k, 6 * k))
        for i in range(k):
            Bb[2 * i:2 * i + 2, 6 * i:6 * i + 6] = B[i].T
        return cls(C, B, B.transpose(1, 0, 2).reshape(6, 2 * k), Bb, float(mu))

    def terms(self, u: np.ndarray):
        """For directions u (q, 6): h (q, k), support points p (q, k, 6), curvature
        directions g (q, k, 6), |B^T u| (q, k; 1 where 0) and B^T u (q, k, 2). The Hessian
        of h_i is ``mu / |B_i^T u| g_i g_i^T`` (rank one: the disk's rim curvature)."""
        q, k = len(u), len(self.C)
        al = (u @ self.Bm).reshape(q, k, 2)
        na = np.sqrt(np.einsum("qij,qij->qi", al, al))
        safe = np.where(na > 1e-300, na, 1.0)
        ah = al / safe[..., None]
        h = u @ self.C.T + self.mu * na
        p = self.C + self.mu * (ah.reshape(q, 2 * k) @ self.Bb).reshape(q, k, 6)
        perp = ah[..., ::-1] * np.array([-1.0, 1.0])
        g = (perp.reshape(q, 2 * k) @ self.Bb).reshape(q, k, 6)
        return h, p, g, safe, al

    def h(self, u: np.ndarray) -> np.ndarray:
        """(q, k) per-contact support values for directions u (q, 6)."""
        al = (u @ self.Bm).reshape(len(u), len(self.C), 2)
        return u @ self.C.T + self.mu * np.sqrt(np.einsum("qij,qij->qi", al, al))


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (3)."""
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def _residual(D: Disks, u, t, nu, md, la, be, terms):
    """KKT residual (q, 8 + 3k) of :func:`newton_l1`'s system at the given state."""
    h, p, g, na, al = terms
    cur, flat, off = md == CURVED, md == FLAT, md == INACTIVE
    lc = np.where(off, 0.0, la)
    k = len(D.C)
    r0 = 8 + 3 * np.arange(k)
    R = np.empty((len(u), 8 + 3 * k))
    R[:, :6] = (np.einsum("qi,qia->qa", np.where(cur, lc, 0.0), p)
                + np.where(flat, lc, 0.0) @ D.C
                + np.where(flat[..., None], be, 0.0).reshape(len(u), -1) @ D.Bm.T
                - nu[:, None] * u)
    R[:, 6] = lc.sum(axis=1) - 1.0
    R[:, 7] = 0.5 * (np.einsum("qa,qa->q", u, u) - 1.0)
    R[:, r0] = np.where(off, la, np.where(flat, u @ D.C.T, h) - t[:, None])
    R[:, r0[:, None] + [1, 2]] = np.where(flat[..., None], al, be)
    return R


def newton_l1(D: Disks, u: np.ndarray, mode: np.ndarray, lam: np.ndarray,
              beta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """Local minima of ``h(u) = max_i h_i(u)`` on the unit sphere, from q starts at once.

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
    mode; lam; the lowest h(u) of a start given up on, +inf if none). A start is given up
    when its h exceeds WANDER times the best converged value (after 3 steps), or is not
    below it after NEWTON_ITERS steps, or after MAX_ITERS. Every finite value is an upper
    bound of eps (h(u) >= eps for every unit u), and eps itself where the start lay in the
    global minimum's basin.
    """
    q, k = mode.shape
    mu = D.mu
    n = 8 + 3 * k
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    mode, lam, beta = mode.copy(), lam.copy(), beta.copy()
    t = np.where(mode > 0, D.h(u), -np.inf).max(axis=1)
    nu = t.copy()
    ok = np.zeros(q, bool)
    since = np.zeros(q, int)  # steps since the touching face last changed
    live = np.arange(q)
    i6, r0 = np.arange(6), 8 + 3 * np.arange(k)
    BT = np.swapaxes(D.B, 1, 2)  # (k, 2, 6)
    best = low = np.inf  # the lowest converged value; the lowest h where a start was dropped
    for step in range(MAX_ITERS):
        uu, tt, nn = u[live], t[live], nu[live]
        md, la, be = mode[live], lam[live], beta[live]
        terms = D.terms(uu)
        h, _, _, na, al = terms
        R = _residual(D, uu, tt, nn, md, la, be, terms)
        off = md == INACTIVE
        over = np.where(off, h - tt[:, None], -np.inf)
        neg = np.where(off, np.inf, la)
        nb = np.sqrt(np.einsum("qij,qij->qi", be, be))
        outside = (md == FLAT) & (nb > mu * la * (1 + 1e-9) + KKT_TOL)
        kink = (md == CURVED) & (na <= KINK)
        res = np.abs(R).max(axis=1)
        conv = ((res <= KKT_TOL) & (over.max(axis=1) <= SIGN_TOL)
                & (neg.min(axis=1) >= -SIGN_TOL) & ~outside.any(axis=1) & ~kink.any(axis=1))
        ok[live[conv]] = True
        if conv.any():
            best = min(best, float(h[conv].max(axis=1).min()))
        # a start whose h is far above the best end so far after a few steps is wandering
        # (a facet far from the touching face): measured, those never converge
        lost = (step >= 3) & (h.max(axis=1) > WANDER * best) & ~conv
        # past NEWTON_ITERS only the starts still below the best end go on (a singular
        # face converges linearly: two mirror contacts, measured ~30 steps)
        lost |= (step >= NEWTON_ITERS) & (h.max(axis=1) >= best) & ~conv
        if step == MAX_ITERS - 1:
            lost |= ~conv
        low = min(low, float(h[lost].max(axis=1).min())) if lost.any() else low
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
                uu[qi] += 1e-6 * np.einsum("qaj,qj->qa", D.B[ci], be[qi, ci] / nb[qi, ci, None])
                md[qi, ci] = CURVED
                be[qi, ci] = 0.0
            fold = kink & ~(drop[:, None] | swap)  # at the kink: the whole disk touches
            md[fold] = FLAT
            be[fold] = mu * la[fold, None] * al[fold] / na[fold, None]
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
        if changed[keep].any():  # the state moved: terms and residual there
            uu /= np.linalg.norm(uu, axis=1, keepdims=True)
            terms = D.terms(uu)
            R = _residual(D, uu, tt, nn, md, la, be, terms)
        else:
            terms = tuple(x[keep] for x in terms)
            R = R[keep]
        _, p, g, na, _ = terms
        cur, flat, off = md == CURVED, md == FLAT, md == INACTIVE
        lc = np.where(off, 0.0, la)
        m = len(live)
        J = np.zeros((m, n, n))
        J[:, :6, :6] = np.einsum("qia,qib->qab", np.where(cur, mu * lc / na, 0.0)[..., None]
                                 * g, g)
        J[:, i6, i6] -= nn[:, None]
        J[:, :6, 7] = -uu
        grad = np.where(cur[..., None], p, 0.0) + np.where(flat[..., None], D.C, 0.0)
        J[:, :6, r0] = np.swapaxes(grad, 1, 2)  # column lam_i: p_i (curved), C_i (flat)
        fb = np.where(flat[..., None, None], BT, 0.0)  # (m, k, 2, 6)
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
        try:
            dz = np.linalg.solve(J, -R[..., None])[..., 0]
        except np.linalg.LinAlgError:  # a singular face: least squares, start by start
            dz = np.stack([np.linalg.lstsq(Jq, -Rq, rcond=None)[0]
                           for Jq, Rq in zip(J, R, strict=True)])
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
        eps[ok] = D.h(u[ok]).max(axis=1)
    return eps, u, mode, lam, low


def is_saddle(D: Disks, u: np.ndarray, mode: np.ndarray, lam: np.ndarray, t: float) -> bool:
    """Whether the KKT point (u, mode, lam, value t) of :func:`newton_l1` is a saddle: on
    the directions d that keep every touching part touching to first order (p_i . d = 0
    for curved contacts with lam_i > 0, C_i . d = 0 and B_i^T d = 0 for flat ones, u . d =
    0), h changes by ``d^T (sum lam_i H_i - t I) d / 2``; a negative value there, along a
    direction (either sign) that raises no other contact at t to first order, is a saddle
    of the max (Newton on the KKT system converges to those as readily as to minima). A
    contact at t with lam_i ~ 0 (mirror-symmetric grasps) only blocks the directions that
    raise it."""
    h, p, g, na, _ = D.terms(u[None])
    h, p, g, na = h[0], p[0], g[0], na[0]
    cur, flat = mode == CURVED, mode == FLAT
    strong = cur & (lam > SIGN_TOL)
    A = np.vstack([u[None], p[strong], D.C[flat]] + [D.B[i].T for i in np.flatnonzero(flat)])
    _, sv, vt = np.linalg.svd(A)
    N = vt[int((sv > 1e-9 * sv[0]).sum()):].T  # (6, free) directions along the face
    if N.shape[1] == 0:
        return False
    H = np.einsum("i,ia,ib->ab", np.where(cur, D.mu * lam / na, 0.0), g, g) - t * np.eye(6)
    ev, vec = np.linalg.eigh(N.T @ H @ N)
    weak = ~strong & ~flat & (h >= t - SIGN_TOL * max(1.0, abs(t)))
    for j in np.flatnonzero(ev < -1e-9 * max(1.0, abs(t))):
        d = N @ vec[:, j]
        rise = p[weak] @ d
        if (rise <= 1e-9).all() or (rise >= -1e-9).all():
            return True
    return False


def start_contacts(start: np.ndarray, D: Disks) -> np.ndarray:
    """(n,) the contact whose disk plane each start point lies on (to 1e-9 of the scale),
    -1 for none (then it seeds no active set). The polygons' layout (contact-major, equal
    counts: harness.analytic.wrench) is tried first, every contact where it does not fit."""
    Q = np.linalg.qr(D.B)[0]  # (k, 6, 2) orthonormal basis of each disk's plane
    n, k = len(start), len(D.C)
    tol = 1e-9 * max(1.0, float(np.abs(start).max()))
    if n % k == 0:
        i = np.repeat(np.arange(k), n // k)
        d = start - D.C[i]
        res = d - np.einsum("naj,nj->na", Q[i], np.einsum("naj,na->nj", Q[i], d))
        if (np.einsum("na,na->n", res, res) <= tol * tol).all():
            return i
    d = start[:, None, :] - D.C[None]  # (n, k, 6)
    off = d - np.einsum("kaj,nkj->nka", Q, np.einsum("kaj,nka->nkj", Q, d))
    res = np.linalg.norm(off, axis=-1)
    i = np.argmin(res, axis=1)
    return np.where(res[np.arange(n), i] <= tol, i, -1)


def eps_l1_newton(r: np.ndarray, n_in: np.ndarray, mu: float, rho: float, start: np.ndarray,
                  hull=None) -> float | None:
    """eps of the circular-cone L1 GWS by :func:`newton_l1`, or None where this path does
    not answer (the caller then runs the certified cutting planes).

    r: (k, 3) contact points minus the reference point (m); n_in: (k, 3) inward unit
    normals; ``start`` (n, 6) points of the body (the inscribed polygons' wrenches) and
    ``hull`` their ready hull. Starts: every facet of conv(start) with offset <= the
    smallest support value over all facet normals (the ray from the origin to the
    nearest boundary point x* = eps u* leaves conv(start), which lies inside the body,
    through a facet of offset <= eps), each with the face its vertices give (a contact
    with three vertices on the facet FLAT, with one or two CURVED) and multipliers from
    the facet point nearest the origin. The answer: the lowest converged non-saddle
    value. None when the origin is not inside conv(start) (a grasp FC at most with
    circular cones), when no start converged, or when the answer exceeds a facet normal's
    support value (the minimum was missed). Agreement with the certified value: tests and
    docs/metrics.md.
    """
    start = np.asarray(start, float)
    if hull is None:
        hull = qhull(start)
    if hull is None:
        return None
    eq = hull.equations
    off, nrm = -eq[:, -1], eq[:, :6]
    D = Disks.of(np.asarray(r, float), np.asarray(n_in, float), mu, rho)
    k = len(D.C)
    upper = float(D.h(nrm).max(axis=1).min())
    inside = off.min() > FC_TOL
    if upper <= FC_TOL:
        return 0.0  # a direction in which the body does not reach past the origin
    if not inside:  # FC at most with circular cones: the ray argument needs the origin
        return None  # inside (Newton from the separating facets: measured up to 6x slower)
    cand = np.flatnonzero(off <= upper * (1 + 1e-9))
    simp = hull.simplices[cand]
    v = start[simp]  # (q, 6, 6)
    try:  # barycentric weights of the facet's point nearest the origin (off * normal)
        bary = np.linalg.solve(np.swapaxes(v, 1, 2), (off[cand, None] * nrm[cand])[..., None])
        bary = bary[..., 0]
    except np.linalg.LinAlgError:
        bary = np.full(simp.shape, 1.0 / simp.shape[1])
    cid = start_contacts(start, D)[simp]
    q = len(cand)
    lam = np.zeros((q, k))
    cnt = np.zeros((q, k), int)
    dsum = np.zeros((q, k, 6))  # sum of bary (w_v - C_i) over contact i's vertices
    for j in range(simp.shape[1]):
        ok = cid[:, j] >= 0
        c = cid[ok, j]
        lam[ok, c] += bary[ok, j]
        cnt[ok, c] += 1
        dsum[ok, c] += bary[ok, j, None] * (v[ok, j] - D.C[c])
    # three vertices of one polygon span its plane: the facet holds that whole disk's plane
    mode = np.where(cnt >= 3, FLAT, np.where(cnt > 0, CURVED, INACTIVE))
    beta = np.einsum("kja,qka->qkj", np.linalg.pinv(D.B), dsum) * (mode == FLAT)[..., None]
    eps, u, md, la, low = newton_l1(D, nrm[cand], mode, lam, beta)
    fin = np.flatnonzero(np.isfinite(eps))
    best, last = np.inf, np.nan
    for j in fin[np.argsort(eps[fin])]:  # lowest first; one saddle check per distinct value
        if abs(eps[j] - last) <= 1e-12 * last:
            continue
        last = eps[j]
        if not is_saddle(D, u[j], md[j], la[j], eps[j]):
            best = float(eps[j])
            break
    if not np.isfinite(best) or best > upper * (1 + 1e-12) or low < best * (1 - 1e-9):
        return None  # no end, or a start given up on was lower than the answer
    return best
