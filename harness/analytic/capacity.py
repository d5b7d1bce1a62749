"""Analytic capacity per direction: the largest disturbance a grasp resists along one wrench.

For a unit direction ``u = (u_f, u_t)`` of the rho-scaled wrench space (docs/metrics.md),
the disturbance ``t * (u_f, rho * u_t)`` (N, N m; t in newtons) is resisted when four
hard-finger contact forces inside their friction cones sum to the opposite wrench,

    sum_i (f_i, (p_i - c) x f_i / rho) = -t u,      f_i in cone_i,

with a normal-force budget of 1: ``sum_i f_i.n_in <= 1`` (``model="l1"``) or each
``f_i.n_in <= 1`` (``model="linf"``). The capacity is the largest such t, i.e. the radial
function of the grasp wrench space (GWS) in direction ``-u``; it is dimensionless (newtons
of disturbance per newton of normal-force budget), so the simulated breaking magnitude
compares with ``budget_n * capacity``. Because the GWS contains the origin-centred ball of
radius epsilon and touches it at its closest facet, ``min_u capacity_l1(u) = eps_l1`` and
``min_u capacity_linf(u) = eps_linf`` (Ferrari & Canny 1992), which the tests check.

- ``cone="linear"``: the m-edge inscribed cones of harness.analytic.friction.cone_edges with
  the first edge towards the contacts' centroid (the linearisation behind eps_l1 / eps_linf
  in harness.analytic.wrench.primitive_wrenches), one LP (scipy HiGHS) for all directions
  of a grasp: the blocks are independent, so one call amortises the solver set-up.
- ``cone="circular"``: the exact Coulomb cones, a small second-order cone program per
  direction: in the contact frame ``f_i = a_i n_in + mu (b_i t1 + c_i t2)`` with
  ``a_i >= |(b_i, c_i)|`` (four 3-D Lorentz cones), 5 equality rows (the wrench has no
  component orthogonal to u) plus the budget rows, maximise ``t = -u . sum_i w(f_i)``.
  Solved for all directions at once by a batched primal-dual interior-point method
  (:mod:`harness.analytic.cone_ipm`) with Nesterov-Todd scaling and Mehrotra's
  predictor-corrector (the cone-LP algorithm of CVXOPT:
  Vandenberghe 2010, "The CVXOPT linear and quadratic cone program solvers", sections 2-4;
  Andersen, Roos & Terlaky 2003), ~10 iterations of 9x9 normal equations (both budgets
  with four slacks: L1's three extra ones are fixed at 1, so one batch holds both models),
  solved by a QR factor of the scaled constraint matrix, with one step of iterative
  refinement near the optimum. :func:`circular_capacities` batches grasps x directions x
  models in one call (the solver's cost is Python overhead per iteration, not size). Each
  direction stops on a certified bracket: ``lo`` = the value of the current primal point
  (inside its cones, budget rescaled to hold exactly; accepted where its wrench is along
  -u to 1e-10), ``hi = h(v)`` with ``v = T y - u`` built from the equality rows' dual
  (``-u.v = 1``; dependent equality rows, e.g. coplanar contacts or mu = 0, are replaced
  by an orthonormal basis of their row space first), where h is the GWS support function,
  closed form for circular cones (docs/metrics.md): per contact ``max(0, g.n_in + mu |g_tan|)``,
  ``g = v_f + (v_t x (p_i - c)) / rho``, maxed over contacts for L1, summed for Linf
  (weak duality: any point t(-u) of the GWS has ``t = t(-u).v <= h(v)``, whatever v).
  A direction whose bracket has not closed after IPM_MAX_ITERATIONS (not seen on the
  tests' grasps; a safeguard) is solved by the reference method, column generation
  (``method="column_generation"``): the LP over the current edges gives ``lo`` (its forces
  lie in the circular cones), its dual gives ``hi = h(y)``, the maximisers of h (one edge
  per contact) are added as new columns until ``hi - lo <= tol``. ``lo`` is returned.

Grasps that do not resist a direction (not force closure) have capacity 0 there, never
NaN; contacts with non-finite values have capacity 0 everywhere.
"""

from __future__ import annotations

import numpy as np

from harness.analytic.cone_ipm import circular_wrenches, ipm_capacities
from harness.analytic.friction import check_mu
from harness.analytic.friction import cone_edges as _cone_edges
from harness.core import defaults
from harness.core.errors import HarnessError

MODELS = ("l1", "linf")
CONES = ("linear", "circular")
ZERO_TOL = 1e-9  # capacities (dimensionless) below this are 0: HiGHS' feasibility tolerance
CIRCULAR_RTOL = 1e-6  # relative bracket width where column generation stops (HiGHS ~1e-7)
CIRCULAR_ATOL = 1e-10  # absolute bracket width (directions of capacity ~0)
CIRCULAR_MAX_ROUNDS = 60  # column-generation rounds; the bracket is still valid if reached
METHODS = ("ipm", "column_generation")  # circular cones: the fast solver and the reference
IPM_RTOL = 1e-8  # the IPM's bracket width: ~1 iteration more than 1e-6 (superlinear end)


def direction_capacity(points, normals, com, rho: float, mu: float, directions,
                       model: str = "l1", cone: str = "linear",
                       cone_edges: int = defaults.CONE_EDGES) -> np.ndarray:
    """Largest resisted disturbance magnitude per direction, (D,) float >= 0, never NaN.

    points (4, 3): contact points (m, object frame); normals (4, 3): outward unit normals;
    com (3,): wrench reference point (m); rho: torque scale (m); mu: Coulomb coefficient;
    directions (D, 6): unit directions (u_f, u_t) of the rho-scaled wrench space
    (normalised here); model: "l1" (sum of normal forces <= 1) or "linf" (each <= 1);
    cone: "linear" (``cone_edges``-edge inscribed cones) or "circular" (exact cones;
    ``cone_edges`` only seeds the column generation). Returns t per direction: the
    disturbance ``t * (u_f, rho * u_t)`` (N, N m) is resisted with that normal-force budget.
    """
    return capacity_bracket(points, normals, com, rho, mu, directions, model, cone,
                            cone_edges)[0]


def capacity_bracket(points, normals, com, rho: float, mu: float, directions,
                     model: str = "l1", cone: str = "linear", cone_edges: int = defaults.CONE_EDGES,
                     rtol: float | None = None,
                     method: str = "ipm") -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi), each (D,): certified bounds on the capacity (``lo`` = the returned value).

    For ``cone="linear"`` lo == hi (the LP optimum). For ``cone="circular"`` hi is the
    circular support function at a dual point, so ``lo <= exact <= hi`` whatever the
    number of iterations; ``rtol``: relative bracket width where the solver stops
    (None: IPM_RTOL for the IPM, CIRCULAR_RTOL for column generation);
    ``method``: "ipm" (the batched interior-point method, default) or
    "column_generation" (the slower reference); other arguments as
    :func:`direction_capacity`.
    """
    if cone not in CONES:
        raise HarnessError(f"cone = {cone!r} is unknown; allowed: {', '.join(CONES)}")
    if method not in METHODS:
        raise HarnessError(f"method = {method!r} is unknown; allowed: {', '.join(METHODS)}")
    mu, rho = _check_problem((model,), mu, rho)
    m = int(cone_edges)
    if m < 3:
        raise HarnessError(f"cone_edges = {m} is out of range; allowed: >= 3")
    u = unit_directions(directions)
    pts = np.asarray(points, float)
    nrm = np.asarray(normals, float)
    c = np.asarray(com, float).reshape(3)
    if pts.shape != (4, 3) or nrm.shape != (4, 3):
        raise HarnessError(f"points and normals must be (4, 3), got {pts.shape} and "
                           f"{nrm.shape}")
    zeros = np.zeros(len(u))
    nlen = np.linalg.norm(nrm, axis=1)
    if not (np.isfinite(pts).all() and np.isfinite(nrm).all() and np.isfinite(c).all()
            and (nlen > 1e-12).all()) or len(u) == 0:
        return zeros, zeros.copy()
    nrm = nrm / nlen[:, None]
    r = pts - c
    toward = pts.mean(axis=0) - pts  # same first-edge convention as primitive_wrenches
    edges = _cone_edges(nrm, mu, m, toward=toward)  # (4, m, 3), unit normal component
    if cone == "linear":
        lo, _ = _solve(r, edges, u, rho, model)
        return lo, lo.copy()
    if method == "column_generation":
        return _circular(r, nrm, edges, u, rho, mu, model,
                         _check_rtol(CIRCULAR_RTOL if rtol is None else rtol))
    rtol = _check_rtol(IPM_RTOL if rtol is None else rtol)
    lo, hi, ok = _circular_ipm(r, -nrm, u, rho, mu, model, rtol)
    if not ok.all():  # safeguard: the reference method for what the IPM left open
        bad = np.flatnonzero(~ok)
        lo[bad], hi[bad] = _circular(r, nrm, edges, u[bad], rho, mu, model, rtol)
    return lo, hi


def _check_problem(models, mu, rho) -> tuple[float, float]:
    """Validated (mu, rho) for a capacity call; each of ``models`` must be in MODELS."""
    for model in models:
        if model not in MODELS:
            raise HarnessError(f"model = {model!r} is unknown; allowed: {', '.join(MODELS)}")
    rho = float(rho)
    if not (np.isfinite(rho) and rho > 0):
        raise HarnessError(f"rho = {rho} must be a finite length > 0 (m)")
    return check_mu(mu), rho


def circular_capacities(points, normals, com, rho: float, mu: float, directions,
                        models: tuple[str, ...] = MODELS,
                        rtol: float = IPM_RTOL) -> dict[str, np.ndarray]:
    """Circular-cone capacities of G grasps x D directions x models in one IPM batch.

    points, normals (G, 4, 3): contact points (m, object frame) and outward unit normals;
    com (3,): wrench reference point (m); rho: torque scale (m); mu: Coulomb coefficient;
    directions (D, 6) shared by every grasp, or (G, D, 6) per grasp (unit directions of
    the rho-scaled wrench space, normalised here); models: any of "l1", "linf". Returns
    {model: (G, D) float >= 0, never NaN}: the values of :func:`direction_capacity` with
    ``cone="circular"`` (each certified to ``rtol``; one batch amortises the solver's
    Python overhead over every problem, which dominates at these sizes). Grasps with
    non-finite contacts get 0.
    """
    rtol = _check_rtol(rtol)
    models = tuple(models)
    mu, rho = _check_problem(models, mu, rho)
    pts = np.asarray(points, float)
    nrm = np.asarray(normals, float)
    if pts.ndim != 3 or pts.shape[1:] != (4, 3) or nrm.shape != pts.shape:
        raise HarnessError(f"points and normals must be (G, 4, 3), got {pts.shape} and "
                           f"{nrm.shape}")
    g = len(pts)
    u = np.asarray(directions, float)
    if u.ndim == 2:
        u = np.broadcast_to(u, (g, *u.shape))
    if u.ndim != 3 or len(u) != g:
        raise HarnessError(f"directions must be (D, 6) or (G, D, 6) with G = {g}, got "
                           f"{np.shape(directions)}")
    d = u.shape[1]
    u = unit_directions(u.reshape(-1, 6)).reshape(g, d, 6)
    c = np.asarray(com, float).reshape(3)
    out = {model: np.zeros((g, d)) for model in models}
    nlen = np.linalg.norm(nrm, axis=2)
    good = (np.isfinite(pts).all(axis=(1, 2)) & np.isfinite(nrm).all(axis=(1, 2))
            & (nlen > 1e-12).all(axis=1) & bool(np.isfinite(c).all()))
    idx = np.flatnonzero(good)
    if not (len(idx) and d and models):
        return out
    n_in = -nrm[idx] / nlen[idx][..., None]
    wrench = circular_wrenches(pts[idx] - c, n_in, rho, mu)  # (G', 6, 12)
    k = len(models)
    # Problems ordered (model, grasp, direction).
    wb = np.broadcast_to(wrench[None, :, None], (k, len(idx), d, 6, 12)).reshape(-1, 6, 12)
    ub = np.broadcast_to(u[idx][None], (k, len(idx), d, 6)).reshape(-1, 6)
    l1 = np.repeat(np.array([model == "l1" for model in models]), len(idx) * d)
    lo, _, ok = ipm_capacities(wb, ub, l1, rtol, CIRCULAR_ATOL, ZERO_TOL)
    if not ok.all():  # safeguard: the reference method for what the IPM left open
        flat = lo.reshape(k, len(idx), d)
        for j, gi, di in zip(*np.nonzero(~ok.reshape(k, len(idx), d)), strict=True):
            gg = idx[gi]
            flat[j, gi, di] = capacity_bracket(pts[gg], nrm[gg], c, rho, mu, u[gg, di][None],
                                               models[j], "circular", rtol=rtol,
                                               method="column_generation")[0][0]
        lo = flat.reshape(-1)
    lo = lo.reshape(k, len(idx), d)
    for j, model in enumerate(models):
        out[model][idx] = lo[j]
    return out


def _check_rtol(rtol) -> float:
    rtol = float(rtol)
    if not (np.isfinite(rtol) and rtol >= 0):
        raise HarnessError(f"rtol = {rtol} is out of range; allowed: a finite number >= 0")
    return rtol


def unit_directions(directions) -> np.ndarray:
    """(D, 6) wrench directions normalised; a one-line error for a bad shape, a
    non-finite or a zero direction."""
    u = np.asarray(directions, float)
    if u.ndim != 2 or u.shape[1] != 6:
        raise HarnessError(f"directions must be (D, 6) wrench directions, got {u.shape}")
    size = np.linalg.norm(u, axis=1)
    if not (np.isfinite(u).all() and (size > 1e-12).all()):
        raise HarnessError("directions must be finite and non-zero (unit 6-vectors)")
    return u / size[:, None]


def _wrench_columns(r: np.ndarray, forces: np.ndarray, rho: float) -> np.ndarray:
    """Wrenches (..., 4, k, 6) of forces (..., 4, k, 3) at lever arms r (4, 3)."""
    tau = np.cross(np.broadcast_to(r[:, None, :], forces.shape), forces) / rho
    return np.concatenate([forces, tau], axis=-1)


def _solve(r: np.ndarray, edges: np.ndarray, u: np.ndarray, rho: float,
           model: str) -> tuple[np.ndarray, np.ndarray]:
    """One block LP for D directions: max t_d s.t. W_d lam_d + t_d u_d = 0, budget, >= 0.

    edges: (4, m, 3) shared by every direction, or (D, 4, k, 3) per direction (unit normal
    component, so a contact's normal force is the sum of its lambdas). Returns (t (D,),
    y (D, 6)): y is the dual of the equality rows, scaled so that ``-u_d . y_d = 1``.
    """
    from scipy.optimize import linprog
    from scipy.sparse import block_diag

    d = len(u)
    per_dir = edges.ndim == 4
    cols = _wrench_columns(r, edges, rho)  # (4, k, 6) or (D, 4, k, 6)
    k = cols.shape[-2]
    nlam = 4 * k
    wb = np.swapaxes(cols.reshape(*cols.shape[:-3], nlam, 6), -1, -2)  # (.., 6, nlam)
    nb = 1 if model == "l1" else 4
    budget = np.ones((1, nlam)) if model == "l1" else np.kron(np.eye(4), np.ones((1, k)))
    # Variables per block: [lam (nlam), t]; objective -sum t.
    eq_blocks = [np.hstack([wb[i] if per_dir else wb, u[i][:, None]]) for i in range(d)]
    a_eq = block_diag(eq_blocks, format="csr")
    a_ub = block_diag([np.hstack([budget, np.zeros((nb, 1))])] * d, format="csr")
    cost = np.zeros(d * (nlam + 1))
    cost[nlam::nlam + 1] = -1.0
    # t needs no upper bound: the budget bounds lam, hence W lam = -t u.
    res = linprog(cost, A_ub=a_ub, b_ub=np.ones(d * nb), A_eq=a_eq, b_eq=np.zeros(6 * d),
                  bounds=(0, None), method="highs", options={"presolve": False})
    if res.status != 0:
        raise HarnessError(f"capacity LP failed ({res.message}); inputs: {d} directions")
    t = res.x[nlam::nlam + 1].copy()
    t[t < ZERO_TOL] = 0.0
    y = np.asarray(res.eqlin.marginals, float).reshape(d, 6)
    return t, y


def _support_circular(r: np.ndarray, n_in: np.ndarray, y: np.ndarray, rho: float,
                      mu: float, model: str,
                      with_forces: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    """Circular-cone GWS support h(y) (D,) and each contact's maximising force (D, 4, 3)."""
    g = y[:, None, :3] + np.cross(y[:, None, 3:], r[None]) / rho  # (D, 4, 3)
    gn = np.einsum("dij,ij->di", g, n_in)
    gt = g - gn[..., None] * n_in
    gtn = np.linalg.norm(gt, axis=-1)
    per = np.maximum(0.0, gn + mu * gtn)  # (D, 4): best wrench of each contact along y
    h = per.max(axis=1) if model == "l1" else per.sum(axis=1)
    if not with_forces:
        return h, None
    # Where g is (nearly) along the normal every rim point is as good and gt is rounding
    # noise whose direction is not tangent: use the axis force n_in instead (the support
    # value is unchanged), and re-project the others so each column stays in its cone.
    big = gtn > 1e-9 * np.linalg.norm(g, axis=-1)
    tang = np.where(big[..., None], gt / np.where(big, gtn, 1.0)[..., None], 0.0)
    tang -= np.einsum("dij,ij->di", tang, n_in)[..., None] * n_in
    size = np.linalg.norm(tang, axis=-1, keepdims=True)
    tang = np.where(size > 0.5, tang / np.where(size > 0.5, size, 1.0), 0.0)
    return h, n_in + mu * tang


def _circular(r, nrm, edges, u, rho, mu, model, rtol):
    """Column generation over circular-cone edges (the reference); see the module docstring."""
    n_in = -nrm
    d = len(u)
    cols = np.broadcast_to(edges, (d, *edges.shape)).copy()  # (D, 4, k, 3)
    lo = np.zeros(d)
    hi = np.full(d, np.inf)
    todo = np.arange(d)
    for _ in range(CIRCULAR_MAX_ROUNDS):
        t, y = _solve(r, cols[todo], u[todo], rho, model)
        lo[todo] = t
        # Dual sign convention independent: orient y so that -u.y > 0, then normalise.
        s = -np.einsum("dj,dj->d", u[todo], y)
        y = np.where((s < 0)[:, None], -y, y)
        s = np.abs(s)
        ok = s > 1e-12
        h, best = _support_circular(r, n_in, y, rho, mu, model)
        bound = np.where(ok, h / np.where(ok, s, 1.0), np.inf)
        hi[todo] = np.minimum(hi[todo], np.maximum(bound, t))
        gap = hi[todo] - lo[todo]
        done = gap <= CIRCULAR_ATOL + rtol * lo[todo]
        if done.all():
            break
        # New columns: the circular-cone force each contact uses along y. Converged
        # directions leave todo; they get a copy of an existing edge so that the array
        # stays rectangular.
        cols = np.concatenate([cols, cols[:, :, :1, :]], axis=2)
        cols[todo, :, -1, :] = best
        todo = todo[~done]
    lo[lo < ZERO_TOL] = 0.0
    hi = np.maximum(hi, lo)
    return lo, hi


def _circular_ipm(r: np.ndarray, n_in: np.ndarray, u: np.ndarray, rho: float, mu: float,
                  model: str, rtol: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One grasp's circular-cone capacities of D directions (:func:`ipm_capacities`).

    r (4, 3): lever arms p_i - c (m); n_in (4, 3): inward unit normals; u (D, 6) unit.
    """
    wrench = circular_wrenches(r[None], n_in[None], rho, mu)
    d = len(u)
    return ipm_capacities(np.broadcast_to(wrench, (d, 6, 12)), u, np.full(d, model == "l1"),
                          rtol, CIRCULAR_ATOL, ZERO_TOL)
