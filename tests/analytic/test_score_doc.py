"""docs/metrics.md's ScoreConfig reference table is harness.core.params' markdown_table of
ScoreConfig: default, unit, allowed values and help come from the one declaration of each
field (the [metrics] TOML checks, `harness score`'s flags and --help read the same one), so
a new or renamed scoring setting cannot go undocumented. To refresh it after a change:
print(markdown_table([ScoreConfig]))."""

from __future__ import annotations

from pathlib import Path

from harness.analytic.metrics import ScoreConfig
from harness.core.testing import assert_table_is_declared

DOC = Path(__file__).resolve().parents[2] / "docs" / "metrics.md"


def test_the_reference_table_is_the_declaration():
    assert_table_is_declared(DOC, "metrics", [ScoreConfig])
