"""Bisection of a disturbance: the largest load a grasp holds along one direction.

One bisection for the shake's ``mode = "bisect"`` (grip units, harness.sim.profiles) and
the answers in g (multiples of the weight, harness.sim.gravity_multiple): a trial at the
top of the bracket, then ``iters`` halvings of [0, top].
"""

from __future__ import annotations

import math
from collections.abc import Callable


def bisect(trial: Callable[[float], dict], top: float, iters: int
           ) -> tuple[float, float, dict | None, dict | None]:
    """Largest held ``x`` in [0, top] -> (lo, hi, result at lo, result at hi); ``trial(x)``
    returns a trial record with ``held``. Held at ``top``: (top, NaN, result, None)."""
    res = trial(top)
    if res["held"]:
        return top, math.nan, res, None
    lo, hi, res_lo, res_hi = 0.0, top, None, res
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        r = trial(mid)
        if r["held"]:
            lo, res_lo = mid, r
        else:
            hi, res_hi = mid, r
    return lo, hi, res_lo, res_hi


def bisection_record(res_lo: dict | None, res_hi: dict | None, steps: int) -> dict:
    """The row of a bisection: the measurements of the largest held trial (of the breaking
    one if none held), held / status / unstable of the bracket, ``steps`` simulated."""
    res = dict(res_hi if res_lo is None else res_lo)
    res["held"] = res_lo is not None
    res["status"] = "held" if res_hi is None else res_hi["status"]
    res["unstable"] = res_hi is not None and res_hi["unstable"]
    res["sim_steps"] = steps
    return res
