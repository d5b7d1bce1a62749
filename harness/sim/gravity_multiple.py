"""Answers in physical units: how many g a grasp holds per axis, and a shake given in g.

The load is an acceleration ``a = k g`` of the object along a force axis ``e`` (±x, ±y,
±z of the object's frame = the world at t = 0; the settle turns the object by < 3 deg),
applied as the body force ``m a`` at its centre of mass (``xfrc_applied``): the load the
object feels when the hand accelerates at ``k g`` along ``-e``, or when the hand is turned
so that ``k`` times gravity pulls along ``e``. MuJoCo's gravity must be off
(``SceneConfig.gravity = False``, checked): the body force is then the whole load, the six
axes are independent, and the answer compares one to one with the analytic capacity
against a pure force; with gravity on the -z trials would carry k + 1 g and +z k - 1 g.
docs/protocol.md ("Answers in physical units") has the reasons and the measurements.

* **Gravity multiple** (``GAnswers.g_multiples``): per axis the largest multiple of the
  weight held, by bisection of *rising* steps on ``[0, g_max]`` (``g_iters`` halvings):
  each step rises along the smoothstep at ``g_rise_rate`` grip/s, then holds for
  ``window_s``. Bisection, not a ramp: the reported multiple is a load the grasp actually
  held for the whole window, and ``multiple + resolution`` one it did not (a ramp's break
  is a load passed while rising, never held). Rising, not instantaneous: a step is a shock
  load that breaks earlier than quasi-static loading (docs/protocol.md, "Protocol v2.1").
* **Shake in g** (``GAnswers.shake_amplitude_g`` > 0): per axis one trial of the body
  force ``m A g sin(2 pi f t)`` for ``window_s`` (f = ``shake_frequency_hz``).
* **Analytic counterpart**: the circular-cone L1 capacity against a pure force along the
  axis, times the compliant grip's normal-force total ``4 x grip_force_n``, over ``m g``.

Rows go to the trial table after a grasp's other trials (``G_LABELS`` / ``SHAKE_LABELS``),
with the extra columns ``G_TRIAL_COLUMNS``; :func:`g_outcomes` turns them into grasps.csv
columns.
"""

from __future__ import annotations

import math

import numpy as np

from harness.core.errors import ConfigError
from harness.sim.bisection import bisect, bisection_record
from harness.sim.scene import N_FINGERS

AXES = ("px", "mx", "py", "my", "pz", "mz")       # +x, -x, +y, -y, +z, -z
G_LABELS = tuple(f"g_{a}" for a in AXES)          # the gravity-multiple rows' direction
SHAKE_LABELS = tuple(f"shake_{a}" for a in AXES)  # the shake-in-g rows' direction
# trial columns added when a g feature ran: the multiple of the weight (held / shaken),
# the smallest multiple that broke (bisection; NaN if none up to g_max or a shake row) and
# the analytic capacity of that axis in g (the grasps' column: g_capacity_<axis>)
G_TRIAL_COLUMNS = ["g_multiple", "g_break", "g_capacity"]


def force_axes() -> np.ndarray:
    """(6, 6) unit directions of the scaled wrench space along +x, -x, ..., -z (no torque)."""
    eye = np.eye(6)
    return np.stack([s * eye[a] for a in range(3) for s in (1.0, -1.0)])


def enabled(shake) -> bool:
    """Whether any g feature runs (then the trial table has ``G_TRIAL_COLUMNS``)."""
    return bool(shake.g.g_multiples) or shake.g.shake_amplitude_g > 0


def check_scene(shake, scene) -> None:
    """The g multiple needs gravity off (module docstring): one line naming the fix."""
    if shake.g.g_multiples and scene.gravity:
        raise ConfigError("g_multiples = true needs gravity = false: the body force k m g "
                          "along each axis is the whole load (with gravity on, -z would "
                          "carry k + 1 g); set [simulation] gravity = false")


def g_capacities(points, normals, com, rho: float, mu: float, mass_kg: float,
                 grip_force_n: float, gravity_mps2: float) -> np.ndarray:
    """(6,) analytic capacity per axis (``AXES`` order) in multiples of the weight.

    The circular-cone L1 capacity t (sum of normal forces <= 1) of a pure force along the
    axis resists the force ``t x 4 grip_force_n`` N with the compliant grip's normal-force
    total: ``k = 4 t grip / (m g)``. L1 and circular because the compliant fingers keep
    the sum of the normal forces near 4 x grip and MuJoCo's elliptic cones are the exact
    Coulomb cones (docs/protocol.md, "Answers in physical units").
    """
    from harness.analytic.capacity import circular_capacities
    t = circular_capacities(np.asarray(points, float)[None], np.asarray(normals, float)[None],
                            np.asarray(com, float), rho, mu, force_axes(),
                            models=("l1",))["l1"][0]
    # the L1 budget of the compliant grip: its normal forces sum to ~N_FINGERS x grip
    return N_FINGERS * np.asarray(t, float) * grip_force_n / (mass_kg * gravity_mps2)


def bisect_g(sim, u: np.ndarray, weight: float, shake):
    """Largest multiple of ``weight`` (grip units) held along ``u`` in [0, g_max], rising
    steps at ``g_rise_rate`` -> (lo g, hi g or NaN, result at lo or None, result at hi or
    None)."""
    return bisect(lambda k: sim.trial(u, k * weight, "step", rise_rate=shake.g.g_rise_rate),
                  shake.g.g_max, shake.g.g_iters)


def g_rows(rows, sim, weight: float, caps_g: np.ndarray, shake, failed_rec=None,
           not_run=None) -> None:
    """Append a grasp's g rows to ``rows`` (shake.py's ``_Rows``): six bisections when
    ``g_multiples``, six shakes when ``shake_amplitude_g`` > 0. ``failed_rec``: the settle
    record of a grasp that did not settle (its rows are not run: ``not_run(rec)``, NaN
    multiples: the outcome was decided before any load, it is not "0 g")."""
    axes = force_axes()
    if shake.g.g_multiples:
        for i, u in enumerate(axes):
            if failed_rec is not None:
                _add(rows, G_LABELS[i], u, 0.0, not_run(failed_rec), math.nan,
                     (math.nan, math.nan, caps_g[i]), "step")
                continue
            steps0 = sim.steps
            lo, hi, res_lo, res_hi = bisect_g(sim, u, weight, shake)
            res = bisection_record(res_lo, res_hi, sim.steps - steps0)
            brk = math.nan if res_hi is None else hi * weight
            _add(rows, G_LABELS[i], u, lo * weight, res, brk, (lo, hi, caps_g[i]), "step")
    amp = shake.g.shake_amplitude_g
    if amp > 0:
        for i, u in enumerate(axes):
            res = not_run(failed_rec) if failed_rec is not None \
                else sim.trial(u, amp * weight, "shake")
            g = math.nan if failed_rec is not None else amp
            _add(rows, SHAKE_LABELS[i], u, amp * weight, res, math.nan,
                 (g, math.nan, caps_g[i]), "shake")


def _add(rows, label, u, mag, res, brk, g3, profile) -> None:
    """One row through ``rows.add`` plus the g columns and this row's own profile."""
    rows.add(label, u, mag, res, brk, None)
    row = rows.rows[-1]
    row["profile"] = profile
    row.update(dict(zip(G_TRIAL_COLUMNS, (float(g3[0]), float(g3[1]), float(g3[2])),
                        strict=True)))


def without_g_rows(trials):
    """``trials`` without the rows of the answers in g: they are not hold trials (they
    give their own columns, :func:`g_outcomes`)."""
    if len(trials) and "g_multiple" in trials and "direction" in trials:
        return trials[~trials["direction"].isin(G_LABELS + SHAKE_LABELS)]
    return trials


def g_outcomes(grasps, trials):
    """grasps.csv columns from the g rows of ``trials``; ``grasps`` unchanged without them.

    ``g_hold_<axis>`` (largest multiple held; NaN for a grasp that never settled),
    ``g_hold_min`` (the weakest axis), ``g_capacity_<axis>`` and ``g_capacity_min`` (the
    analytic counterpart, of the planned contacts), and with the shake in g
    ``g_shake_held`` (held in all six shakes; NaN for a grasp that never settled).

    With execution noise (an ``execution`` column, K executions per grasp) each execution
    is one attempt: ``g_hold_<axis>`` is the median over the settled executions and
    ``g_shake_held`` the fraction of settled executions that held all six shakes (never
    the first execution's value: the executions differ). Without it there is one
    execution, and these are its values.
    """
    if not len(trials) or "g_multiple" not in trials or "direction" not in trials:
        return grasps
    import pandas as pd
    g = grasps.copy()
    ids = g["grasp_id"]
    t = trials.assign(execution=trials["execution"] if "execution" in trials else 0,
                      settled=trials["settled"] if "settled" in trials else True)
    rows = t[t["direction"].isin(G_LABELS)]
    if len(rows):
        # per grasp x axis: median over executions (NaN multiples: never settled)
        hold = rows.groupby(["grasp_id", "direction"])["g_multiple"].median().unstack()
        cap = rows.groupby(["grasp_id", "direction"])["g_capacity"].first().unstack()
        for lab, ax in zip(G_LABELS, AXES, strict=True):
            g[f"g_hold_{ax}"] = hold[lab].reindex(ids).to_numpy() if lab in hold else np.nan
        for lab, ax in zip(G_LABELS, AXES, strict=True):
            g[f"g_capacity_{ax}"] = cap[lab].reindex(ids).to_numpy() if lab in cap else np.nan
        g["g_hold_min"] = g[[f"g_hold_{a}" for a in AXES]].min(axis=1, skipna=False)
        g["g_capacity_min"] = g[[f"g_capacity_{a}" for a in AXES]].min(axis=1, skipna=False)
    shakes = t[t["direction"].isin(SHAKE_LABELS)]
    if len(shakes):
        per = shakes.groupby(["grasp_id", "execution"]).agg(
            held=("held", "all"), settled=("settled", "all"))
        ok = per[per["settled"]]
        frac = ok["held"].astype(float).groupby(level="grasp_id").mean()
        g["g_shake_held"] = pd.Series(frac).reindex(ids).to_numpy(dtype=float)
    return g
