"""docs/protocol.md's parameter table names every field of the simulation protocol's
configs (ShakeConfig, SceneConfig and its HandConfig) and nothing else, so a new or renamed
parameter cannot go undocumented (each row gives the default and the reason for it)."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

from harness.sim.hand import HandConfig
from harness.sim.protocol import ShakeConfig
from harness.sim.scene import SceneConfig

DOC = Path(__file__).resolve().parents[2] / "docs" / "protocol.md"


def _table_names() -> list[str]:
    text = DOC.read_text()
    table = text.split("## Parameters", 1)[1]
    names = []
    for line in table.splitlines():
        if not line.startswith("| `"):
            if names and not line.startswith("|"):
                break
            continue
        first = line.split("|")[1]
        names += re.findall(r"`([a-z_0-9]+)`", first)
    return names


def test_parameter_table_matches_the_configs():
    fields = {f.name for c in (ShakeConfig, SceneConfig, HandConfig)
              for f in dataclasses.fields(c)} - {"hand"}  # (SceneConfig.hand: the HandConfig)
    names = _table_names()
    assert len(names) == len(set(names)), "a parameter has two rows"
    rows = set(names)
    assert not fields - rows, f"undocumented in docs/protocol.md: {sorted(fields - rows)}"
    assert not rows - fields, f"rows for parameters that do not exist: {sorted(rows - fields)}"


def test_the_profiles_line_names_every_registered_profile():
    """The registry is the list: docs/protocol.md's "Profiles" names its members in its
    order (a profile added to harness.sim.profiles needs its doc)."""
    from harness.sim.profiles import PROFILES
    line = next(ln for ln in DOC.read_text().splitlines() if ln.startswith("* **Profiles**"))
    assert f"`{' | '.join(PROFILES)}`" in line, (line, list(PROFILES))
