"""docs/planners.md's PlanConfig reference table is harness.core.params' markdown_table of
PlanConfig: default, unit, allowed values and help come from the one declaration of each
field (the [planner] TOML checks, `harness plan`'s flags and --help read the same one), so
a new or renamed planner setting cannot go undocumented. To refresh it after a change:
print(markdown_table([PlanConfig]))."""

from __future__ import annotations

from pathlib import Path

from harness.core.testing import assert_table_is_declared
from harness.planners import PlanConfig

DOC = Path(__file__).resolve().parents[2] / "docs" / "planners.md"


def test_the_reference_table_is_the_declaration():
    assert_table_is_declared(DOC, "planner", [PlanConfig])
