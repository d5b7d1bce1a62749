"""The report's plots (PNG): hold rate vs ε, ROC, calibration, ε by strategy, breaking."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from harness.core.stats import auc, binned_hold_rate, roc_curve, seeded_rng
from harness.report.breaking import weakest_break
from harness.report.tables import (
    METRIC_LABEL,
    POPULATIONS,
    as_float,
    population,
    predictors_present,
)

POPULATION_TITLE = {"end_to_end": "end to end\n(never-settled grasps count as not held)",
                    "settled": "conditional on settling\n(never-disturbed grasps left out)"}


def _figure(**kw):
    """(None, a Figure on an Agg canvas): no pyplot (its import and figure manager cost
    ~0.3 s and nothing here is shown); the None stands where callers pass ``plt``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(**kw)
    FigureCanvasAgg(fig)
    return None, fig


def _save(plt, fig, path: Path, dpi: int = 100, tight: bool = True) -> None:
    """Write the figure as PNG (atomically); ``tight`` crops it to what is drawn plus
    savefig's 0.1 in pad, as ``bbox_inches="tight"`` does, with one draw instead of two
    (:func:`_tight_png`); ``tight=False`` for a figure laid out by hand."""
    from harness.core.io import write_atomic, write_with
    if tight:
        write_atomic(path, _tight_png(fig, dpi))
    else:
        write_with(path, lambda p: fig.savefig(p, dpi=dpi, format="png"), suffix=".tmp.png")
    if plt is not None:
        plt.close(fig)


TIGHT_MARGIN_IN = 3.0  # room drawn around the figure for what sticks out (legends, titles)


def _tight_png(fig, dpi: int) -> bytes:
    """PNG bytes of ``fig`` cropped to its ink plus savefig.pad_inches.

    ``bbox_inches="tight"`` draws the figure once without rendering to measure every
    artist, then again: a third of a plot's time. Here the figure is drawn once on a
    canvas :data:`TIGHT_MARGIN_IN` larger on every side (an explicit bbox: no measuring
    draw) and cropped to the non-white pixels; the same picture, its edges within a pixel
    or two of matplotlib's text boxes. Ink reaching the canvas edge falls back to
    matplotlib's tight bbox."""
    import io

    import matplotlib as mpl
    from matplotlib.transforms import Bbox
    w_in, h_in = fig.get_size_inches()
    m = TIGHT_MARGIN_IN
    box = Bbox.from_extents(-m, -m, w_in + m, h_in + m)
    raw = io.BytesIO()
    fig.savefig(raw, format="rgba", dpi=dpi, bbox_inches=box)
    w_px = int(box.width * dpi)
    a = np.frombuffer(raw.getbuffer(), np.uint8)
    out = io.BytesIO()
    if a.size % (4 * w_px) == 0:
        a = a.reshape(-1, w_px, 4)
        ink = (a != 255).any(axis=2)
        rows, cols = np.flatnonzero(ink.any(axis=1)), np.flatnonzero(ink.any(axis=0))
        if len(rows) and rows[0] > 0 and cols[0] > 0 and rows[-1] < a.shape[0] - 1 \
                and cols[-1] < a.shape[1] - 1:
            pad = round(mpl.rcParams["savefig.pad_inches"] * dpi)
            r0, r1 = max(rows[0] - pad, 0), min(rows[-1] + 1 + pad, a.shape[0])
            c0, c1 = max(cols[0] - pad, 0), min(cols[-1] + 1 + pad, a.shape[1])
            mpl.image.imsave(out, a[r0:r1, c0:c1], format="png", dpi=dpi)
            return out.getvalue()
    fig.savefig(out, format="png", dpi=dpi, bbox_inches="tight")
    return out.getvalue()


LINESTYLES = ("-", "--", "-.", ":", (0, (5, 1)), (0, (3, 1, 1, 1, 1, 1)))
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")


def plot_hold_vs_eps(g, path: Path, col: str | None = None) -> bool:
    """Fraction of grasps held in every disturbance (the AUCs' label) per ε quantile bin
    and strategy, end to end and conditional on settling; axes fitted to the data; the
    legend sits outside the axes, off the points."""
    from harness.report.strategies import eps_column
    col = col or eps_column(g)
    if col is None:
        return False
    label = METRIC_LABEL.get(col, col)
    plt, fig = _figure(figsize=(10, 4))
    axes = [fig.add_subplot(1, 2, i + 1) for i in range(2)]
    drawn = False
    for ax, pop in zip(axes, POPULATIONS, strict=True):
        d = population(g, pop)
        ys = []
        for i, s in enumerate(dict.fromkeys(d["strategy"]) if len(d) else []):
            ds = d[d["strategy"] == s]
            e = as_float(ds[col]).to_numpy()
            ok = np.isfinite(e)
            y = ds["held_all"].to_numpy(float)[ok]
            bins = binned_hold_rate(e[ok], y, np.ones(len(y)), seeded_rng(f"bin|{pop}|{s}"))
            if not bins:
                continue
            x, r, lo, hi, n = (np.array(v) for v in zip(*bins, strict=True))
            ax.errorbar(x, r, yerr=[r - lo, hi - r], marker=MARKERS[i % len(MARKERS)],
                        capsize=3, label=s)
            ys += [lo.min(), hi.max()]
            drawn = True
        ax.set_xlabel(f"{label} (median of its quantile bin)")
        if ys:
            lo_, hi_ = min(ys), max(ys)
            pad = max(0.05, 0.08 * (hi_ - lo_))
            ax.set_ylim(max(-0.02, lo_ - pad), min(1.02, hi_ + pad))
        ax.set_title(f"{POPULATION_TITLE[pop]}: {len(d)} grasps", fontsize=9)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("held in every disturbance\n(fraction of grasps, 95 % bootstrap CI)")
    if drawn:
        h, lab = axes[0].get_legend_handles_labels()
        h2, lab2 = axes[1].get_legend_handles_labels()
        seen = dict(zip(lab + lab2, h + h2, strict=True))
        axes[1].legend(seen.values(), seen.keys(), title="strategy", loc="upper left",
                       bbox_to_anchor=(1.02, 1.0), borderaxespad=0)
    else:
        axes[0].text(0.5, 0.5, "no shaken grasps", ha="center", transform=axes[0].transAxes)
    fig.suptitle(f"Held in every disturbance vs {label} (≤ 5 quantile bins per strategy)",
                 y=1.04)
    _save(plt, fig, path)
    return True


def roc_predictors(d, cols: list[str]) -> tuple[list[str], list[str], dict[str, str]]:
    """(drawn, constant, identical) of an ROC panel: predictors with a defined AUC and more
    than one value; those constant on ``d`` (skipped, listed in a note); and {predictor:
    the drawn one whose ranking it repeats} (same curve, drawn with its own style)."""
    from harness.report.predictors import identical_predictors
    y = d["held_all"].to_numpy(bool)
    drawn, const = [], []
    for col in cols:
        s = as_float(d[col]).to_numpy()
        ok = np.isfinite(s)
        if ok.any() and np.ptp(s[ok]) == 0:
            const.append(col)
        elif math.isfinite(auc(s[ok], y[ok])):
            drawn.append(col)
    return drawn, const, identical_predictors(d, drawn)


def plot_roc(g, path: Path) -> bool:
    """ROC of every predictor (label: held in every disturbance), pooled, both
    populations; constant predictors are skipped (a note lists them), curves that repeat
    another predictor's ranking get their own line style and offset markers and say so,
    and the chance diagonal is always drawn."""
    plt, fig = _figure(figsize=(11, 5.5))
    cols = predictors_present(g)
    for i, pop in enumerate(POPULATIONS):
        ax = fig.add_subplot(1, 2, i + 1)
        ax.plot([0, 1], [0, 1], color="0.5", ls=":", lw=1.0, label="chance (AUC 0.5)",
                zorder=0)
        d = population(g, pop)
        y = d["held_all"].to_numpy(bool)
        drawn, const, same = roc_predictors(d, cols) if len(d) else ([], [], {})
        for k, col in enumerate(drawn):
            s = as_float(d[col]).to_numpy()
            ok = np.isfinite(s)
            fpr, tpr = roc_curve(s[ok], y[ok])
            lab = f"{METRIC_LABEL.get(col, col)}: AUC {auc(s[ok], y[ok]):.3f}"
            if col in same:
                lab += f" (identical to {METRIC_LABEL.get(same[col], same[col])})"
            step = max(1, len(fpr) // 8)
            ax.plot(fpr, tpr, ls=LINESTYLES[k % len(LINESTYLES)],
                    marker=MARKERS[k % len(MARKERS)], markevery=(k % step, step),
                    markersize=4, lw=1.3, label=lab)
        ax.set_xlim(-0.01, 1.01)
        ax.set_ylim(-0.01, 1.01)
        ax.set_xlabel("false positive rate")
        ax.set_ylabel("true positive rate")
        ax.set_aspect("equal")
        ax.set_title(f"{POPULATION_TITLE[pop]}: {len(d)} grasps, {int(y.sum())} held in "
                     "all", fontsize=9)
        if not drawn:
            ax.text(0.5, 0.6, "no predictor with a defined AUC\n(one class only, or "
                    "constant)", ha="center", transform=ax.transAxes, fontsize=8)
        if const:
            ax.text(0.98, 0.02, "constant, not drawn:\n" + ", ".join(
                METRIC_LABEL.get(c, c) for c in const), ha="right", va="bottom",
                transform=ax.transAxes, fontsize=7, color="0.3")
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.15), fontsize=7, ncol=2)
    fig.suptitle("Predicting 'held in every disturbance' (pooled over strategies)", y=1.02)
    _save(plt, fig, path)
    return True


def plot_reliability(g, path: Path) -> bool:
    """Reliability diagram of each probability-valued predictor (P(FC)): x = mean
    predicted probability per equal-width bin, y = observed fraction held in every
    disturbance with its Wilson 95 % interval, n per bin; the diagonal is perfect
    calibration. Not drawn (False) when no such predictor was computed."""
    from harness.report.predictors import reliability
    rel = reliability(g)
    if not rel or not len(population(g, "end_to_end")):
        return False
    plt, fig = _figure(figsize=(10, 4.5))
    for i, pop in enumerate(POPULATIONS):
        ax = fig.add_subplot(1, 2, i + 1)
        ax.plot([0, 1], [0, 1], color="0.5", ls=":", lw=1.0, label="perfectly calibrated")
        for k, (col, per) in enumerate(rel.items()):
            bins = per[pop]
            if not bins:
                continue
            x = np.array([b["mean_predicted"] for b in bins])
            r = np.array([b["observed"] for b in bins])
            lo = np.array([b["ci"][0] for b in bins])
            hi = np.array([b["ci"][1] for b in bins])
            ax.errorbar(x, r, yerr=[r - lo, hi - r], marker=MARKERS[k], capsize=3,
                        label=METRIC_LABEL.get(col, col))
            for xb, yb, b in zip(x, r, bins, strict=True):
                ax.annotate(f"n {b['n']}", (xb, yb), textcoords="offset points",
                            xytext=(4, -10), fontsize=7)
        ax.set_xlim(-0.02, 1.02)
        ax.set_ylim(-0.02, 1.02)
        ax.set_aspect("equal")
        ax.set_xlabel("mean predicted probability in the bin (10 equal-width bins)")
        ax.grid(alpha=0.3)
        ax.set_title(POPULATION_TITLE[pop], fontsize=9)
    fig.axes[0].set_ylabel("observed: held in every disturbance\n(Wilson 95 % CI)")
    fig.axes[1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0)
    fig.suptitle("Reliability diagram: observed hold vs predicted probability", y=1.02)
    _save(plt, fig, path)
    return True




def plot_eps_by_strategy(g, path: Path) -> bool:
    """ε per strategy, one panel per object (objects have different ε scales, so they are
    not pooled); n under each box."""
    from harness.report.strategies import eps_column
    col = eps_column(g)
    if col is None or not len(g):
        return False
    label = METRIC_LABEL.get(col, col)
    objects = list(dict.fromkeys(g["object"].astype(str)))
    strategies = list(dict.fromkeys(g["strategy"]))
    ncol = min(4, len(objects))
    nrow = math.ceil(len(objects) / ncol)
    plt, fig = _figure(figsize=(3.2 * ncol, 3.2 * nrow))
    for i, o in enumerate(objects):
        ax = fig.add_subplot(nrow, ncol, i + 1)
        d = g[g["object"].astype(str) == o]
        data = [as_float(d.loc[d["strategy"] == s, col]).dropna().to_numpy()
                for s in strategies]
        keep = [k for k, x in enumerate(data) if len(x)]
        if keep:
            ax.boxplot([data[k] for k in keep],
                       tick_labels=[f"{strategies[k]}\nn {len(data[k])}" for k in keep])
        ax.tick_params(axis="x", labelsize=7, rotation=45)
        ax.set_title(o, fontsize=9)
        if i % ncol == 0:
            ax.set_ylabel(label)
    fig.suptitle(f"{label} per strategy, one panel per object (scales differ)", y=1.02)
    fig.tight_layout()
    _save(plt, fig, path)
    return True


def plot_breaking(g, trials, grip_force_n: float | None, path: Path) -> bool:
    """Bisection / ramp: breaking magnitude vs ε_L1 · grip force, one point per direction.

    shake.py's ``break_magnitude`` is relative to the grip force in the rho-scaled wrench
    space of the metrics, so ``break_magnitude * grip`` (N) is comparable with ``ε * grip``;
    directions that never broke (NaN) are left out.
    """
    if "break_magnitude" not in trials or not as_float(trials["break_magnitude"]).notna() \
            .any():
        return False
    key = ["task_id", "grasp_id"]
    m = trials[key + ["break_magnitude"]].merge(g[key + ["eps_l1", "strategy"]], on=key)
    plt, fig = _figure(figsize=(7, 4))
    ax = fig.add_subplot(111)
    grip = grip_force_n or 1.0
    for s in dict.fromkeys(m["strategy"]):
        d = m[m["strategy"] == s]
        ax.scatter(d["eps_l1"] * grip, d["break_magnitude"] * grip, s=8, label=s, alpha=0.6)
    weakest = weakest_break(trials, g)  # ε is a min over directions: compare like with like
    ax.scatter(weakest["eps_l1"] * grip, weakest["break_magnitude"] * grip, s=30,
               facecolors="none", edgecolors="k", label="weakest direction per grasp")
    lim = float(np.nanmax(m["eps_l1"] * grip)) if len(m) else 1.0
    ax.plot([0, lim], [0, lim], "k:", lw=0.8, label="break = ε·grip")
    # docs/protocol.md: a compliant grip keeps the total normal force near 4 x grip
    ax.plot([0, lim], [0, 4 * lim], "k--", lw=0.8, label="break = 4 ε·grip")
    ax.set_xlabel("ε_L1 × grip force (N)")
    ax.set_ylabel("simulated breaking magnitude × grip force (N)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0, fontsize=8)
    _save(plt, fig, path)
    return True
