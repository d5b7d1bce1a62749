"""docs/metrics.md's ScoreConfig reference table is harness.core.params' markdown_table of
ScoreConfig: default, unit, allowed values and help come from the one declaration of each
field (the [metrics] TOML checks, `harness score`'s flags and --help read the same one), so
a new or renamed scoring setting cannot go undocumented. To refresh it after a change:
print(markdown_table([ScoreConfig]))."""

from __future__ import annotations

from pathlib import Path

from harness.analytic.metrics import ScoreConfig
from harness.core.params import markdown_table

DOC = Path(__file__).resolve().parents[2] / "docs" / "metrics.md"


def test_the_reference_table_is_the_declaration():
    text = DOC.read_text()
    begin, end = "<!-- parameters [metrics]: generated -->", "<!-- end -->"
    assert begin in text, f"docs/metrics.md lacks the marker {begin}"
    got = text.split(begin, 1)[1].split(end, 1)[0].strip()
    table = markdown_table([ScoreConfig])
    assert got == table, f"docs/metrics.md's [metrics] table differs; regenerate it:\n{table}"
