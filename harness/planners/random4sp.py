"""Random4SP (Borst, Fischer, Hirzinger 2003, "Grasping the dice by dicing the grasp").

Four distinct surface samples are drawn uniformly at random (each sample equally
likely), a cheap pre-filter rejects candidates that are certainly not force closure,
and the survivors get the full force-closure test (harness.analytic.metrics.force_closure).

Pre-filter (Borst 2003 §II-D): a force F makes an angle > 90 deg + atan(mu) with every
inward contact normal iff it lies in the polar of every friction cone; then no
combination of contact forces has a positive component along F, the grasp cannot
resist -F, and it is not force closure. Two guesses for F: the opposite of the bisector
of the two most divergent normals, and the opposite of the mean normal. Conservative
(it never rejects a force-closure grasp): the circular cone contains the inscribed
polygon the metrics use, so its polar is the smaller one.
"""

from __future__ import annotations

import time

import numpy as np

from harness.planners.planner import (
    STOP_ITERATIONS,
    STOP_TIME,
    GraspAccumulator,
    Planner,
    random_quadruples,
    register_planner,
)

BLOCK = 256  # candidates drawn per block: the rng stream is independent of test speed
PREFILTER_TOL = 1e-9  # reject only when the angle exceeds the bound by this (cosine) margin


def draw_candidates(rng: np.random.Generator, n: int, size: int) -> np.ndarray:
    """(size, 4) distinct sample indices per row, each 4-subset equally likely
    (planner.random_quadruples; the name harness/cli/score.py uses)."""
    return random_quadruples(rng, n, size)


def borst_prefilter(normals_out: np.ndarray, mu: float) -> np.ndarray:
    """(G,) bool: True = keep for the full test (the guesses did not break the grasp).

    normals_out: (G, 4, 3) outward unit normals. A guess F breaks the grasp when
    angle(F, n_in_i) > 90 deg + atan(mu) for every contact i, i.e.
    F_hat . n_in_i < -sin(atan(mu)).
    """
    n_in = -np.asarray(normals_out, float)
    g = len(n_in)
    bound = -np.sin(np.arctan(float(mu))) - PREFILTER_TOL
    # Guess 1: opposite of the bisector of the two most divergent normals.
    dots = np.einsum("gij,gkj->gik", n_in, n_in)
    flat = dots.reshape(g, 16).argmin(axis=1)
    ia, ib = np.divmod(flat, 4)
    rows = np.arange(g)
    bis = n_in[rows, ia] + n_in[rows, ib]
    # Guess 2: opposite of the mean normal.
    mean = n_in.mean(axis=1)
    keep = np.ones(g, bool)
    for guess in (-bis, -mean):
        norm = np.linalg.norm(guess, axis=1)
        usable = norm > 1e-12  # antiparallel normals: the bisector is no direction
        f = guess / np.where(usable, norm, 1.0)[:, None]
        breaks = usable & np.all(np.einsum("gij,gj->gi", n_in, f) < bound, axis=1)
        keep &= ~breaks
    return keep


@register_planner("random4sp")
class Random4SPPlanner(Planner):
    """Borst 2003's random four-point planner.

    From the PlanConfig: prefilter (Borst's two-guess pre-filter before the full test),
    cone_edges (m of the linearised cones in the full force-closure test), test_batch
    (candidates per full-test call: sub-batches of a drawn block, so the time limit is
    checked often without changing which candidates exist), mu and the budgets.
    """

    fc_test = True  # keep only candidates the full force-closure test accepts

    @property
    def prefilter(self) -> bool:
        return self.config.prefilter

    def _run(self, obj, samples, rng, deadline, acc: GraspAccumulator):
        from harness.analytic.metrics import force_closure
        cfg = self.config
        mu, max_iterations = float(cfg.mu), cfg.max_iterations
        pts = np.asarray(samples.points, float)
        nrm = np.asarray(samples.normals, float)
        com, rho = np.asarray(obj.center_mass, float), float(obj.rho)
        n = len(pts)
        stats = {"candidates": 0, "prefilter_passed": 0, "fc_tested": 0, "fc_passed": 0,
                 "prefilter": self.prefilter, "cone_edges": cfg.cone_edges}
        stopped = STOP_TIME
        timed_out = False
        cost = 0.0  # seconds per candidate through the full test (worst seen so far)
        while not acc.full and not timed_out:
            if max_iterations is not None and stats["candidates"] >= max_iterations:
                stopped = STOP_ITERATIONS
                break
            if acc.time_up(deadline):
                break
            block = draw_candidates(rng, n, BLOCK)  # always a full block: same stream
            if max_iterations is not None:
                block = block[: max_iterations - stats["candidates"]]
            s = 0
            while s < len(block):
                # Sub-batch sized to the time left (the candidates do not depend on it).
                left = deadline - time.perf_counter()
                size = (4 if cost == 0.0 else
                        int(np.clip(0.5 * left / cost, 1, cfg.test_batch)))
                cand = block[s:s + size]
                s += len(cand)
                drawn = len(cand)  # cost is per drawn candidate: what the batch size counts
                t_batch = time.perf_counter()
                # each candidate's iteration: its 1-based number in the draw order
                number = stats["candidates"] + 1 + np.arange(drawn)
                keep = (borst_prefilter(nrm[cand], mu) if self.prefilter
                        else np.ones(drawn, bool))
                fc = np.zeros(drawn, bool)
                if keep.any() and not self.fc_test:  # the unfiltered control
                    fc = keep
                    acc.add(cand[keep], iteration=number[keep])
                elif keep.any():
                    fc[keep] = force_closure(pts[cand[keep]], nrm[cand[keep]], com, rho, mu,
                                             cfg.cone_edges)
                    acc.add(cand[fc], iteration=number[fc])
                    cost = max(cost, (time.perf_counter() - t_batch) / drawn)
                # With enough_grasps the run ends on the candidate that made it: the
                # counters stop there too, whatever the sub-batch sizes were.
                used = drawn if acc.stop_iteration is None else \
                    acc.stop_iteration - stats["candidates"]
                stats["candidates"] += used
                stats["prefilter_passed"] += int(keep[:used].sum())
                if self.fc_test:
                    stats["fc_tested"] += int(keep[:used].sum())
                    stats["fc_passed"] += int(fc[:used].sum())  # before de-duplication
                if acc.full:
                    break
                if acc.time_up(deadline):
                    timed_out = True
                    break
        stats["stopped_by"] = stopped
        return stats


@register_planner("random")
class RandomCandidatesPlanner(Random4SPPlanner):
    """Control: Random4SP's uniform candidates kept *unfiltered* (no pre-filter, no FC test).

    Every planner above returns force-closure grasps only, so on their output force
    closure is a constant and cannot be tested as a predictor of the simulated hold. A
    sweep that adds this strategy shakes FC and non-FC grasps from the same distribution,
    which is what the FC-vs-held confusion table and the FC ROC curve need. The config's
    ``prefilter`` is ignored (always off).
    """

    fc_test = False

    @property
    def prefilter(self) -> bool:
        return False
