"""The sweep's tables as the report reads them: grasps.csv / trials.csv / timings.csv typed,
the predictor columns, and the two populations every hold statistic is given for.

Label and populations (the settle gate must not act as the label): see
:mod:`harness.report`.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from harness.analytic import metric_registry as registry
from harness.analytic.metrics import METRICS  # noqa: F401  (registers the built-in metrics)
from harness.core.errors import HarnessError

# Every grasps.csv score column that can predict the hold (those present are used), in
# the report's order, its flags and its probabilities (a reliability diagram is
# meaningful for those): the metric registry's, following its registrations.
PREDICTORS = registry.View(registry.predictors)
BINARY_PREDICTORS = registry.View(lambda: registry.predictors(registry.FLAG))
PROBABILITY_PREDICTORS = registry.View(lambda: registry.predictors(registry.PROBABILITY))
POPULATIONS = ("end_to_end", "settled")
# Per-grasp hold rate of each population (grasps.csv, harness.experiment.pipeline).
RATE_COLUMN = {"end_to_end": "hold_rate", "settled": "hold_rate_settled"}
TRIALS_COLUMN = {"end_to_end": "trials", "settled": "trials_disturbed"}
METRIC_LABEL = registry.LabelView()  # {predictor column: its label}


def load_tables(out_dir: str | Path) -> dict:
    """The sweep's CSV tables as DataFrames (empty for a table that is missing), and the
    CoACD warnings of its task markers (``tasks/<task_id>.json``) under ``markers``."""
    import pandas as pd
    out_dir = Path(out_dir)
    if not (out_dir / "grasps.csv").is_file():
        raise HarnessError(f"{out_dir}: no grasps.csv; give the results folder of a sweep "
                           "(harness run CONFIG writes results/<name>/)")
    t = {}
    for name in ("grasps", "trials", "summary", "timings", "task_errors"):
        p = out_dir / f"{name}.csv"
        t[name] = pd.read_csv(p) if p.is_file() and p.stat().st_size else pd.DataFrame()
    markers = []
    for p in sorted((out_dir / "tasks").glob("*.json")) if (out_dir / "tasks").is_dir() \
            else []:
        try:
            m = json.loads(p.read_text())
        except (OSError, ValueError):
            continue  # a marker being written: the sweep's own merge reports it
        markers.append({"object": m.get("object"), "task_id": m.get("task_id"),
                        "decomposition_warnings": m.get("decomposition_warnings") or []})
    t["markers"] = markers
    t["config"] = _raw_config(out_dir)
    return t


def _raw_config(out_dir: Path) -> dict:
    """config.toml as plain TOML (the few keys the numbers need: planner.max_grasps,
    metrics.metrics); {} when absent or unreadable (report_config names the problem)."""
    import tomllib
    try:
        return tomllib.loads((out_dir / "config.toml").read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return {}


def as_bool(col):
    """True-like values (True, 1, "True", "yes") -> True; NaN and anything else -> False:
    a missing outcome never counts as held. The report's one reading of a flag column."""
    if col.dtype == bool:
        return col
    return col.map(lambda v: v is True or (isinstance(v, (int, float, np.bool_, np.integer))
                                           and not isinstance(v, bool)
                                           and math.isfinite(float(v)) and float(v) == 1)
                   or (isinstance(v, str)
                       and v.strip().lower() in ("true", "1", "1.0", "yes"))).astype(bool)


def as_float(col):
    """A column as floats: numbers as they are, bools (and "true" / "false" in an object
    column) -> 1 / 0, anything else NaN. The report's one reading of a numeric column."""
    import pandas as pd
    if col.dtype == bool:
        return col.astype(float)
    if col.dtype == object:
        m = {"true": 1.0, "false": 0.0}
        col = col.map(lambda v: m.get(v.strip().lower(), v) if isinstance(v, str) else v)
    return pd.to_numeric(col, errors="coerce").astype(float)


def prepare_grasps(g):
    """grasps.csv with every outcome column the report needs, typed.

    Tables written before the settle outcome existed (no ``settled`` column) are read as
    "every shaken grasp settled" and ``settle_source`` says so in report.json.
    """
    g = g.copy()
    n = len(g)
    for c in ("trials", "trials_held"):
        g[c] = as_float(g[c]).fillna(0).astype(int) if c in g else np.zeros(n, int)
    if "trials_disturbed" in g:
        g["trials_disturbed"] = as_float(g["trials_disturbed"]).fillna(0).astype(int)
    if "settled" in g:
        g["settled"] = as_bool(g["settled"])
    elif "trials_disturbed" in g:
        g["settled"] = g["trials_disturbed"] > 0
    else:
        g["settled"] = g["trials"] > 0
    if "trials_disturbed" not in g:
        g["trials_disturbed"] = np.where(g["settled"], g["trials"], 0)
    g["held_all"] = as_bool(g["held_all"]) if "held_all" in g else \
        (g["trials"] > 0) & (g["trials_held"] == g["trials"])
    # recomputed from the counts (the same definitions as pipeline.add_outcomes), so a
    # column that disagrees with its counts cannot slip into a statistic
    t, d, h = (g[c].to_numpy(float) for c in ("trials", "trials_disturbed", "trials_held"))
    with np.errstate(invalid="ignore", divide="ignore"):
        g["hold_rate"] = np.where(t > 0, h / t, np.nan)
        g["hold_rate_settled"] = np.where(d > 0, h / d, np.nan)
    g["force_closure"] = as_bool(g["force_closure"]) if "force_closure" in g else False
    return g


def population(g, name: str):
    """The shaken grasps of population ``name`` (``end_to_end`` | ``settled``)."""
    shaken = g[g["trials"] > 0]
    return shaken if name == "end_to_end" else shaken[shaken["settled"]]


def predictors_present(g) -> list[str]:
    return [c for c in PREDICTORS if c in g and np.isfinite(as_float(g[c])).any()]
