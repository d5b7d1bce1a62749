"""The metric registry: one entry per metric, the list every other list of metrics is read
from — ScoreConfig's validation (so the TOML's ``[metrics] metrics`` and ``harness score
--metrics``), the grasps.csv columns (GraspScores.to_columns), the report's predictors,
their labels, the legend of its predictor table, the epsilon its strategy comparison
normalises and the metrics its execution-noise table ranks, summary.csv's epsilon columns
and the metrics `harness evaluate` computes; tests/analytic/test_metric_registry.py checks
docs/metrics.md's and docs/formats.md's tables against it.

An entry (:class:`Metric`) names the metric as the TOML and the CLI do and lists its
grasps.csv columns (:class:`Column`: the report's label, flag / score / probability, its
place among the report's predictors, whether it is an epsilon, whether summary.csv
summarises it, its place in the execution-noise table), the metrics it needs first,
whether the default selection has it, its phrase in the report's legend, the ScoreConfig
fields written as columns with it, the contacts it models, and the function that computes
it on a batch (:class:`MetricBatch` in, ``{column: (G,) array}`` out, vectorised over the
grasps). harness.analytic.metrics registers the built-ins in the order of their columns;
l1, linf, volume, exact and linf_exact have no function of their own: one pass over the
grasps' L1 hulls computes them together (metrics._score). A new metric is one entry
(docs/extending.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

FLAG, SCORE, PROBABILITY = "flag", "score", "probability"
KINDS = (FLAG, SCORE, PROBABILITY)


@dataclass(frozen=True)
class Column:
    """One grasps.csv column of a metric."""

    name: str
    label: str | None = None  # its name in the report; None: not a predictor of the hold
    kind: str = SCORE  # FLAG (a binary predictor), SCORE or PROBABILITY (P(FC)-like)
    rank: float = math.inf  # place among the report's predictors (ties: registration order)
    # a Ferrari-Canny epsilon (a wrench-space margin): the report's strategy comparison
    # may normalise it per object (the first present, in the predictors' order)
    epsilon: bool = False
    summary: bool = False  # summary.csv has its mean and median per object x strategy x mu
    # place of a score / probability predictor in the report's execution-noise table
    # (ties: registration order); None: not ranked there
    execution_rank: float | None = math.inf


@dataclass(frozen=True, eq=False)
class MetricBatch:
    """What a metric's function gets: the batch after the L1 pass."""

    points: np.ndarray  # (G, 4, 3) contact points, m (non-finite grasps zeroed)
    normals: np.ndarray  # (G, 4, 3) outward unit normals
    com: np.ndarray  # (3,) wrench reference point (centre of mass)
    rho: float  # torque scale, m
    config: object  # the ScoreConfig
    keys: np.ndarray | None  # (G,) stable grasp keys (robust copies), or None: 0..G-1
    reason: np.ndarray  # (G,) the L1 pass's reason (metrics.REASONS)
    columns: Mapping[str, np.ndarray]  # the columns computed so far (its needs among them)


@dataclass(frozen=True)
class Metric:
    """A metric: what ScoreConfig.metrics names, what it writes, how the report shows it."""

    name: str  # as in [metrics] metrics and harness score --metrics
    columns: tuple[Column, ...]  # its grasps.csv columns, in order
    compute: Callable[[MetricBatch], dict[str, np.ndarray]] | None = None
    needs: tuple[str, ...] = ("l1",)  # metrics computed before it (l1 always is)
    default: bool = False  # in ScoreConfig's default selection
    legend: str = ""  # its phrase in the legend of report.md's predictor table
    parameters: tuple[str, ...] = ()  # ScoreConfig fields written as columns (after mu)
    # the fingertip contacts it models (SceneConfig.contact_model: "point" or "soft"); a
    # sweep of point contacts (harness evaluate's) computes the point-contact metrics
    contact_model: str = "point"

    def __post_init__(self) -> None:
        if not (self.name.isidentifier() and self.name == self.name.lower()):
            raise ValueError(f"metric name {self.name!r}: a lower-case identifier")
        if not self.columns or not all(isinstance(c, Column) for c in self.columns):
            raise ValueError(f"metric {self.name!r}: columns must be Column entries")
        bad = [c.name for c in self.columns if c.kind not in KINDS]
        if bad:
            raise ValueError(f"metric {self.name!r}: kind of {bad} not one of {KINDS}")

    @property
    def column_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.columns)


# name -> Metric, in registration order: the order of the metrics everywhere and of
# their columns in grasps.csv
REGISTRY: dict[str, Metric] = {}


def register_metric(metric: Metric) -> Metric:
    """Add ``metric`` after the ones registered before (its columns follow theirs in
    grasps.csv); refused when its name or a column is taken or a metric it needs is not
    registered. Returns it."""
    taken = {c for m in REGISTRY.values() for c in m.column_names}
    if metric.name in REGISTRY:
        raise ValueError(f"metric {metric.name!r} is registered already")
    if clash := sorted(taken & set(metric.column_names)):
        raise ValueError(f"metric {metric.name!r}: columns {clash} belong to another metric")
    if missing := [n for n in metric.needs if n not in REGISTRY]:
        raise ValueError(f"metric {metric.name!r} needs {missing}, not registered")
    REGISTRY[metric.name] = metric
    return metric


def names() -> tuple[str, ...]:
    return tuple(REGISTRY)


def default_names() -> tuple[str, ...]:
    return tuple(n for n, m in REGISTRY.items() if m.default)


def with_needs(requested) -> tuple[str, ...]:
    """``requested`` (registered names) and what they need, in registry order."""
    want: set[str] = set()
    stack = list(requested)
    while stack:
        n = stack.pop()
        if n not in want:
            want.add(n)
            stack.extend(REGISTRY[n].needs)
    return tuple(n for n in REGISTRY if n in want)


def predictors(kind: str | None = None) -> tuple[str, ...]:
    """The predictor columns (those with a label) in the report's order, of one kind or
    all."""
    cols = [c for m in REGISTRY.values() for c in m.columns if c.label is not None]
    cols = sorted(cols, key=lambda c: c.rank)  # stable: ties keep registration order
    return tuple(c.name for c in cols if kind is None or c.kind == kind)


def epsilons() -> tuple[str, ...]:
    """The predictor columns that are an epsilon (``Column.epsilon``), in the report's
    order."""
    eps = {c.name for m in REGISTRY.values() for c in m.columns if c.epsilon}
    return tuple(c for c in predictors() if c in eps)


def execution_predictors() -> tuple[str, ...]:
    """The score and probability predictors the report's execution-noise table ranks,
    in its order (``Column.execution_rank``; ties: registration order)."""
    cols = [c for m in REGISTRY.values() for c in m.columns
            if c.label is not None and c.kind != FLAG and c.execution_rank is not None]
    return tuple(c.name for c in sorted(cols, key=lambda c: c.execution_rank))


def summary_columns() -> tuple[str, ...]:
    """The columns summary.csv gives a mean and median of (``Column.summary``), in
    registration order."""
    return tuple(c.name for m in REGISTRY.values() for c in m.columns if c.summary)


def metric_of(column: str) -> str:
    """The name of the metric that writes ``column`` (KeyError for another column)."""
    for m in REGISTRY.values():
        if column in m.column_names:
            return m.name
    raise KeyError(column)


def compared(contact_model: str = "point") -> tuple[str, ...]:
    """The metrics the report compares (a predictor column) that model
    ``contact_model`` contacts, in registry order."""
    return tuple(n for n, m in REGISTRY.items() if m.contact_model == contact_model
                 and any(c.label is not None for c in m.columns))


def labels() -> dict[str, str]:
    """{predictor column: the report's label}."""
    return {c.name: c.label for m in REGISTRY.values() for c in m.columns
            if c.label is not None}


def legend() -> str:
    """The legend of the report's predictor table: each metric's phrase, in the order of
    its first predictor."""
    order = {c: i for i, c in enumerate(predictors())}
    first = {m.name: min((order[c] for c in m.column_names if c in order), default=len(order))
             for m in REGISTRY.values()}
    ranked = sorted((m for m in REGISTRY.values() if m.legend), key=lambda m: first[m.name])
    return "; ".join(m.legend for m in ranked)


class View(Sequence):
    """A tuple that follows the registry (a metric registered later shows up)."""

    def __init__(self, read: Callable[[], tuple]) -> None:
        self._read = read

    def __getitem__(self, i):
        return self._read()[i]

    def __len__(self) -> int:
        return len(self._read())

    def __eq__(self, other) -> bool:
        return tuple(self) == (tuple(other) if isinstance(other, (tuple, View)) else other)

    __hash__ = None

    def __repr__(self) -> str:
        return repr(self._read())


class LabelView(Mapping):
    """:func:`labels` as a mapping that follows the registry."""

    def __getitem__(self, key):
        return labels()[key]

    def __iter__(self):
        return iter(labels())

    def __len__(self) -> int:
        return len(labels())

    def __repr__(self) -> str:
        return repr(labels())


__all__ = ["FLAG", "PROBABILITY", "REGISTRY", "SCORE", "Column", "LabelView", "Metric",
           "MetricBatch", "View", "compared", "default_names", "epsilons",
           "execution_predictors", "labels", "legend", "metric_of", "names", "predictors",
           "register_metric", "summary_columns", "with_needs"]
