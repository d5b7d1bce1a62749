"""Sweep report: numbers from the results tables, PNG plots, report.md and report.json.

Question answered: do force closure and the ε metrics predict the simulated hold, which
metric predicts it best (and by how much), and which strategy gives grasps that hold?

Label and populations (the settle gate must not act as the label):

* The label is a grasp's ``held_all``: held in every disturbance it was shaken with
  (unstable and jammed trials count as not held; the zero-disturbance control trial
  measures creep and is not a hold trial).
* **End to end**: every shaken grasp; one that never settled (its trials all carry a
  grasp-level status such as ``settle_failed``: it was never disturbed) counts as not held.
* **Conditional on settling**: only grasps that settled. Every hold statistic (hold rate,
  held-in-all, AUC, Spearman, confusion, strategy table) is given for both.

One concept per module, imports pointing down (tests/test_layout.py):

* :mod:`~harness.report.tables`: the CSV tables read and typed, the populations;
* :mod:`~harness.report.values`: numbers made JSON-ready, and their text;
* :mod:`~harness.report.hold`: hold rate and held-in-all of a population;
* :mod:`~harness.report.predictors`: AUC / Spearman of each predictor, the best;
* :mod:`~harness.report.breaking`: the weakest-direction break as the outcome;
* :mod:`~harness.report.strategies`: the strategy table (yield, speed, ε, hold);
* :mod:`~harness.report.findings`: the answers and where grasps were lost;
* :mod:`~harness.report.sections`: the sections of report.md (their numbers
  and Markdown), :func:`compute_numbers`;
* :mod:`~harness.report.numbers`: the sections' numbers
  (statistics from :mod:`harness.core.stats`, settle / fidelity tables from
  :mod:`~harness.report.fidelity`);
* :mod:`~harness.report.plots`: the PNG plots;
* :mod:`~harness.report.pictures`: the grasp pictures;
* :mod:`~harness.report.rendered`: which trials are rendered, and their section;
  :mod:`~harness.report.rendering`: them re-simulated and rendered (harness.sim.render);
* :mod:`~harness.report.drawn`: which PNGs of the last report are kept;
* :mod:`~harness.report.markdown`: :func:`write_report`, report.md and
  report.json, from the sections of :mod:`~harness.report.markdown_findings`
  and :mod:`~harness.report.markdown_tables`;
* :mod:`~harness.report.folder`: the folder's tables checked before a report.

Every number shown is recomputed from grasps.csv / trials.csv / timings.csv (the tests
do so independently); report.json holds all of them, with NaN written as null and a note.
"""

from harness.core.stats import (
    auc,
    auc_bootstrap_ci,
    binned_hold_rate,
    cluster_bootstrap_ci,
    paired_auc_difference,
    resampled_spearman,
    roc_curve,
    spearman,
)
from harness.report.markdown import write_report
from harness.report.pictures import _eye as _eye
from harness.report.pictures import (
    picture_mesh,
    plot_grasp_pictures,
    visible_contacts,
)
from harness.report.plots import plot_hold_vs_eps, plot_reliability
from harness.report.predictors import predictor_rows
from harness.report.sections import compute_numbers
from harness.report.strategies import distinct_contacts
from harness.report.tables import load_tables, prepare_grasps

__all__ = ["auc", "auc_bootstrap_ci", "binned_hold_rate", "cluster_bootstrap_ci",
           "compute_numbers", "distinct_contacts", "load_tables", "paired_auc_difference",
           "picture_mesh", "plot_grasp_pictures", "plot_hold_vs_eps", "plot_reliability",
           "predictor_rows", "prepare_grasps", "resampled_spearman",
           "roc_curve", "spearman", "visible_contacts", "write_report"]
