"""docs/hands.md against the code: the hand table is the registry, the ReachConfig table is
its declaration (harness.core.params' markdown_table; to refresh after a change:
print(markdown_table([ReachConfig]))), and every spec key, status and reach column is
documented."""

from __future__ import annotations

import re
from pathlib import Path

from harness.core.params import markdown_table
from harness.sim.hands import REGISTRY
from harness.sim.hands.spec import _FINGER_KEYS, _HAND_KEYS
from harness.sim.reach import REACH_COLUMNS, STATUSES, ReachConfig

DOC = Path(__file__).resolve().parents[2] / "docs" / "hands.md"
TEXT = DOC.read_text(encoding="utf-8")


def _section(title: str) -> str:
    return TEXT.split(title, 1)[1].split("\n## ", 1)[0]


def test_the_hand_table_is_the_registry():
    rows = re.findall(r"^\| `(\w+)` \| (.*?) \| (.*?) \|$", _section("## The hands"), re.M)
    assert [r[0] for r in rows] == list(REGISTRY)
    for name, spec, what in rows:
        entry = REGISTRY[name]
        assert spec == ("(none)" if entry.spec is None else f"`models/{entry.spec}`")
        assert what == entry.summary


def test_the_reach_table_is_the_declaration():
    begin, end = "<!-- parameters [reach]: generated -->", "<!-- end -->"
    got = TEXT.split(begin, 1)[1].split(end, 1)[0].strip()
    table = markdown_table([ReachConfig])
    assert got == table, f"docs/hands.md's ReachConfig table differs; regenerate it:\n{table}"


def test_every_spec_key_status_and_column_is_documented():
    spec = _section("## Your own MJCF hand")
    for key in sorted(_HAND_KEYS | _FINGER_KEYS):
        assert f"`{key}`" in spec, key
    statuses = _section("## What `harness reach` decides")
    for status in STATUSES:
        assert f"| `{status}` |" in statuses, status
    columns = _section("## The reach table")
    ranges = {"finger1": "finger0", "finger2": "finger0", "wrist_qx": "wrist_qw",
              "wrist_qy": "wrist_qw"}  # written as `finger0` ... `finger3` and the like
    for col in REACH_COLUMNS:
        assert f"`{col}`" in columns or f"`{ranges.get(col, col)}` …" in columns, col
