"""Ferrari-Canny epsilon of the Linf GWS (each normal force <= 1) with linearised cones.

The Linf GWS is the Minkowski sum of the four pyramids conv({0} u {w_ij}_j); its support
function is ``h(u) = sum_i max(0, max_j w_ij . u)``. Its full hull (9^4 = 6561 sums, ~4e5
facets in 6-D) takes seconds per grasp, so eps is found by harness.analytic.hull.inradius
from the L1 hull the force-closure test already built (conv{w_ij} lies inside the Linf
GWS), refining the nearest facets with Minkowski support points until the certified
relative gap is below metrics.LINF_TOL.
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
